# hal: filled in by its owner
