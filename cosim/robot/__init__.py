"""The soft-robot application: the robot builder (control modules), lattice statics and body tables,
the preparers that hand the body and the modules their statics, truth tables, the robot seen from above.

* :mod:`cosim.robot.builder` -- the ``[modules.NAME]`` scene shorthand (a registered scene section);
* :mod:`cosim.robot.statics` -- equilibria of the kirigami lattice (Newton, continuation);
* :mod:`cosim.robot.body_table` -- the body's force-extension curve and bending, cached on disk;
* :mod:`cosim.robot.prepare` -- the registered preparers of ``kirigami_body`` and ``control_module``;
* :mod:`cosim.robot.truth_table` -- logic-gate truth tables of control modules;
* :mod:`cosim.robot.view` -- the robot's crawl drawn from above.

Stands on the framework; nothing in the framework imports it.
"""
