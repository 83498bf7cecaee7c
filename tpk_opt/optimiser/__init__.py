"""The setting problem: at one depth, the valve opening that reaches the target speed under the
overload limit (the NLP per geometry, ``ValveSetting`` and its one classifier), the methods that solve
it by name (Newton, IPOPT, the scan, ``auto``), and ``optimize()``. Built on the design path."""
