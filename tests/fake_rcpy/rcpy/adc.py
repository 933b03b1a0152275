"""Fake ``rcpy.adc``: ``battery.get_voltage()`` (and ``dc_jack``), after rcpy's ``adc.py``,
which wraps librobotcontrol's ``rc_adc_batt()``. The voltage is ``rcpy._board.BOARD.battery_v``."""

from rcpy import _board


class _Battery:
    def get_voltage(self) -> float:
        return float(_board.BOARD.battery_v)


class _DcJack:
    def get_voltage(self) -> float:
        return 0.0


battery = _Battery()
dc_jack = _DcJack()
