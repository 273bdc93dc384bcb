"""The robot package (thesis 5.3): wrapper-layer classes over the EyeBot hardware and RoBIOS."""
