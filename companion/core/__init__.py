"""Pure core: numpy/scipy only. No asyncio, sockets, clocks or logging set-up.

Frame convention everywhere in the core: local tangent plane NED, ``north_m``,
``east_m``; course and heading from north, clockwise positive, wrapped to
(-pi, pi]; bank positive right-wing-down; lateral acceleration positive to the
right (a clockwise turn seen from above). Time is always an argument.
"""
