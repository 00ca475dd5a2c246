"""The VBI physics (no ROS): ``bridge_fe`` (Euler-Bernoulli FE beam), ``damage`` (crack
stiffness loss), ``road`` (ISO 8608 profiles), ``wheel`` (the rigid disk's contact),
``vehicle`` (quarter and half car), ``vbi`` (the coupled time integration, numba),
``traffic`` (other vehicles on the bridge as moving forces, a seeded generator),
``dense_reference`` (a reference integrator for the checks), ``noise``, ``sensor_model``,
``weather`` (a simulated year's air temperature and the bridge's E(T))."""
