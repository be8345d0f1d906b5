"""Constraint utilisation (2.29)-(2.38) of simulated responses."""

import numpy as np
import polars as pl

import oga_rs
import oga_rs.cli
from oga_rs.constraints import utilisation, violations


def test_utilisation_matches_2_30_differences(machine):
    """(2.30) differences of the actual positions over Table 2.2 limits; (2.36), (2.38) currents."""
    sp = pl.read_parquet(oga_rs.cli.DEMO_SETPOINTS)
    r = oga_rs.simulate(machine, sp, kp={"Y": 1.2, "Z": 1.8, "A": 1.0}, kf={"Y": 0.9, "Z": 0.8, "A": 0.9})
    u = utilisation(machine, r)
    for a in ("Y", "Z", "A"):
        v_max, a_max, j_max = machine.limits_internal(a)
        x = r[a].to_numpy()
        te = machine.te
        v = np.diff(x, prepend=x[0]) / te
        acc = np.diff(v, prepend=0.0) / te
        j = np.diff(acc, prepend=0.0) / te
        np.testing.assert_allclose(u[f"{a}_v_util"].to_numpy(), np.abs(v) / v_max, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(u[f"{a}_a_util"].to_numpy(), np.abs(acc) / a_max, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(u[f"{a}_j_util"].to_numpy(), np.abs(j) / j_max, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(
            u[f"{a}_di_util"].to_numpy(), r[f"{a}_di_max"].to_numpy() / machine.current_increment_limit(a)
        )
    table = violations(u)
    assert set(table["constraint"]) == {"v", "a", "j", "i", "di"}
    # DIGEST: stick-slip makes the fixed-gain reference exceed J^max for a few samples.
    assert table.filter(pl.col("constraint") == "j")["worst"].max() > 1.0
    assert table.filter(pl.col("constraint") == "v")["worst"].max() < 1.0
