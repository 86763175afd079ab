"""Names, QoS, validated message/NumPy converters, scenario and event formats of the cell."""
