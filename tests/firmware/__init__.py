"""Host tests of the firmware core and the Linux port, and their helpers."""
