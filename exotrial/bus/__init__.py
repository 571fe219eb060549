"""What the rig's bus carries, described once for the host (device) and the simulated rig
(sim): CiA 402's tables, the rig file's CAN settings and bus arithmetic, the sensors' forms
and their resolved plan (DBC layouts, PDO objects, Xbus packets)."""
