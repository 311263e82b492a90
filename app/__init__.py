"""The ArmCal desktop application (PySide6 + pyqtgraph): the only package where Qt lives."""
