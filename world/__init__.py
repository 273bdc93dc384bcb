"""The world server: EyeBot hardware and RoBIOS services (thesis layers 1-2) for every robot."""
