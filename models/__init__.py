"""The paper's mathematics in numpy: no FMI, no files, no printing.

Fossen & Fjellstad, "Robust adaptive control of underwater vehicles: a comparative study".
Equation numbers in docstrings refer to that paper; notes marked PAPER-NOTES refer to the
reading notes that correct the scan's typos.
"""
