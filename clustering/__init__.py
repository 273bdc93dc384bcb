"""The clustering package (thesis 5.3): control-layer classes, image recognition and calibration."""
