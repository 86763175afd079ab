"""Hardware bridge lifecycle node with a watchdog and safe hold.

Backends: mock-hardware physics (CRAFT under human contact) and UDP real-time target.
"""
