"""Topic names, QoS profiles, numbering, validated message/NumPy converters and the scenario and event formats of the CDPR collision cell."""
