"""Scalars written as YAML 1.1 text that reads back as what was written."""

from __future__ import annotations


def yaml_float(value: float) -> str:
    """
    Return ``value`` as a YAML 1.1 float that reads back exactly (``repr``, round-trip exact).

    YAML 1.1 takes an exponent form only with a decimal point: ``3e-05`` reads as a string,
    so a point is put into the mantissa (``3.0e-05``).
    """
    text = repr(float(value))
    mantissa, e, exponent = text.partition('e')
    if e and '.' not in mantissa:
        text = f'{mantissa}.0e{exponent}'
    return text
