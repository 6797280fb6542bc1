"""Float and fixed-point models of the FAMNN navigation controller."""
