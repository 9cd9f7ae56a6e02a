"""Work on recorded runs without a robot: teach a map from a bag, replay a bag against a map.

An edge over the core and :mod:`snapnav.io` (bags, maps): the same :class:`~snapnav.Navigator`
as on the robot, fed from a file. The CLI's ``snapnav teach --bag`` and ``snapnav evaluate``
are thin wrappers around :func:`~snapnav.offline.teach.teach_from_bag` and
:func:`~snapnav.offline.evaluate.evaluate_run`.
"""
