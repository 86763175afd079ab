# Sourced by run.sh: keep DDS on this machine and off other runs' domains unless the user chose.
# A cell or test run picks its own ROS_DOMAIN_ID (cdpr_msgs_py.isolation); this is the default.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export PYTHONUNBUFFERED=1
