"""Human-cable collision detection, identification, classification, end detection and Strategy 1/2 management; the monitor and arbiter nodes."""
