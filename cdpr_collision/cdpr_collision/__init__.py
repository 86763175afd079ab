"""Human-cable collision detection, identification, classification, end detection, management.

Strategy 1/2 management (paper sections II-VI); the monitor and arbiter nodes.
"""
