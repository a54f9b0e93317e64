"""Scene constants shared by the planar and the MuJoCo renderers."""

#: Standard deviation of the "noise" perturbation (grey levels).
NOISE_SIGMA = 8.0
#: Relief of the "drape" surface (m): more than the paper's 30 cm at about 1 m.
DRAPE_RELIEF = 0.35
#: Transmission of the shadow over the right half in the "split" perturbation.
SPLIT_SHADOW = 0.45
