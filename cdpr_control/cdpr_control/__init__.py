"""CDPR robot model (IGM/IGEM with swivel pulleys and elasticity), trajectory, inverse dynamics.

Also the OSQP tension distribution, the computed-torque joint PID and the controller node.
"""
