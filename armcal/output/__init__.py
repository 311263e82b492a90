"""What leaves ArmCal: corrected robot files and tables, corrected programs, reports."""
