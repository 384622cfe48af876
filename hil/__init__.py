"""CAN hardware-in-the-loop bench: plant and road simulation against the compiled firmware."""
