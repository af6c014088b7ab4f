"""Generic structure from motion (thesis ch. 8, spec §7): matches, motion, triangulation, BA."""
