"""The turret microcontroller's reference firmware (MicroPython, ESP32): copy ``main.py`` to the board.

``python -c "import catmouse.turret.firmware as f, os; print(os.path.dirname(f.__file__))"`` shows
where it is installed. Importing it under CPython runs nothing.
"""
