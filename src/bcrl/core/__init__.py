"""The paper's idea and the maths around it, pure JAX with no I/O: the curriculum (order x
granularity), returns and advantages, trajectories, action distributions, networks."""
