"""CDPR robot model (IGM/IGEM with swivel pulleys and elasticity), trajectory, inverse dynamics, OSQP tension distribution and computed-torque joint PID; the controller node."""
