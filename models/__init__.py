"""The paper's mathematics in numpy: no FMI, no files, no printing.

Fossen & Fjellstad, "Robust adaptive control of underwater vehicles: a comparative study".
Equation numbers in docstrings refer to that paper; where the code departs from the printed
text, ``docs/paper-notes.md`` says why (section named in the docstring) and which test checks it.
"""
