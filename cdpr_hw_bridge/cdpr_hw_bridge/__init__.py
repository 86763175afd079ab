"""Hardware bridge lifecycle node with a mock-hardware physics backend (CRAFT under human
contact) and a UDP real-time-target backend; watchdog and safe hold."""
