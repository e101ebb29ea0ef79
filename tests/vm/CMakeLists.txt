# Harness smoke test: proves the vcan test path end to end (natively or in scripts/vcan-vm).
# Labelled vcan: scripts/test.sh runs it on real vcan and fails when it cannot.
rigdrive_add_gtest(NAME vm_vcan_smoke_test SOURCES vcan_smoke_test.cpp LABELS vcan TIMEOUT 120)
