"""The reconstruction algorithms: first guesses, MART, SMART, SART / SIRT."""
