"""Camera models: the interface, pinhole, Soloff polynomial, rational, two-plane, and their files."""
