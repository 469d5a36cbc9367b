"""Robot-side experiments (delay compensation: Table S2, Fig. 6, Fig. 7 of the paper)."""
