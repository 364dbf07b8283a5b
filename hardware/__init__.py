"""Hardware abstraction layer: device interfaces, shared frame/pose types, drivers and safety."""
