# control: filled in by its owner
