"""The tests mirror the packages: tests/X/ tests lfp_baxter.X and imports that one side (the
learning side, lfp/, or the hardware side, drivers/ calibration/ robots/; core/ is everyone's),
tests/integration/ the two together, tests/support/ the test doubles and helpers they share
(tests/test_layering.py holds the layering of the tests too)."""
