"""The soft-robot application: the robot builder (control modules), lattice statics and body tables,
truth tables, the robot seen from above.

Stands on the framework; nothing in the framework imports it.
"""
