"""Observation files (depi.datafile): round trips bit for bit, and every refusal names the
file, the field and the value."""

import re

import numpy as np
import pytest
import xarray as xr

from depi.datafile import read_observations, write_csv, write_netcdf, write_zarr

HH = ("V", "m", "h", "n")
X4 = ("x0", "x1", "x2", "x3")
WRITERS = {".csv": write_csv, ".nc": write_netcdf, ".zarr": write_zarr}


def twin(N=40, D=4, U=1, seed=1):
    """A twin-like record: t = t0 + n*dt, irrational-looking values, sparse mask."""
    rng = np.random.default_rng(seed)
    t = 0.5 + 0.01 * np.arange(N)
    y = rng.standard_normal((N, D)) * 10.0 ** rng.integers(-300, 300, (N, D))
    mask = rng.random((N, D)) < 0.6
    mask[:, 2] = False  # one component never observed
    y[~mask] = np.nan
    u = rng.standard_normal((N, U)) / 3.0
    return t, y, mask, u


def write_text(path, text):
    path.write_text(text)
    return str(path)


def read(path, components=HH, inputs=()):
    return read_observations(path, component_names=components, input_names=inputs)


# --- round trips ------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", sorted(WRITERS))
def test_round_trip_is_bit_identical(tmp_path, suffix):
    t, y, mask, u = twin()
    path = tmp_path / f"obs{suffix}"
    WRITERS[suffix](path, t, y, mask, u, component_names=HH, input_names=("I_inj",))
    data = read(path, HH, ("I_inj",))
    assert data.path == str(path)
    assert data.t.tobytes() == t.tobytes()
    assert data.y.tobytes() == y.tobytes()  # NaN where unobserved, the same bits elsewhere
    assert np.array_equal(data.mask, mask)
    assert data.inputs.tobytes() == u.tobytes()
    assert data.t0 == 0.5
    assert data.dt == (t[-1] - t[0]) / (len(t) - 1)
    assert abs(data.dt - 0.01) < 1e-15
    assert not data.y.flags.writeable


def test_csv_writes_shortest_repr_and_empty_cells(tmp_path):
    t = np.array([0.0, 0.1, 0.2])
    y = np.array([[0.1, np.nan], [np.nan, np.nan], [1e-300, np.nan]])
    mask = ~np.isnan(y)
    path = tmp_path / "obs.csv"
    write_csv(path, t, y, mask, np.empty((3, 0)), component_names=("x0", "x1"), input_names=())
    # x1 is never observed: no column
    assert path.read_text() == "time,x0\n0.0,0.1\n0.1,\n0.2,1e-300\n"


def test_round_trip_without_inputs(tmp_path):
    t, y, mask, _ = twin(U=0)
    path = tmp_path / "obs.csv"
    write_csv(path, t, y, mask, np.empty((len(t), 0)), component_names=X4)
    data = read(path, X4)
    assert data.inputs.shape == (len(t), 0)
    assert data.y.tobytes() == y.tobytes()


def test_csv_columns_in_any_order_and_missing_values(tmp_path):
    path = write_text(
        tmp_path / "obs.csv",
        "I_inj, h ,time,V\n"
        "1.5,0.25,0.0,-65.0\n"
        "\n"  # blank lines are skipped
        "2.5,,0.02,nan\n"
        "3.5,NaN,0.04,-64.5\n",
    )
    data = read(path, HH, ("I_inj",))
    assert data.t.tolist() == [0.0, 0.02, 0.04]
    assert data.inputs[:, 0].tolist() == [1.5, 2.5, 3.5]
    expected = np.full((3, 4), np.nan)
    expected[:, 0] = [-65.0, np.nan, -64.5]
    expected[:, 2] = [0.25, np.nan, np.nan]
    np.testing.assert_array_equal(data.y, expected)
    assert data.mask.tolist() == [[True, False, True, False], [False] * 4, [True, False, False, False]]
    assert data.dt == 0.02 and data.t0 == 0.0


def test_netcdf3_from_scipy_with_integer_components(tmp_path):
    t = np.arange(5) * 0.1
    obs = np.array([[1.0, 2.0], [np.nan, 3.0], [4.0, np.nan], [5.0, 6.0], [7.0, 8.0]])
    ds = xr.Dataset(
        {"observations": (("component", "time"), obs.T)},  # either dimension order
        coords={"time": t, "component": np.array([3, 1])},
    )
    path = tmp_path / "obs.nc"
    ds.to_netcdf(path, engine="scipy")
    data = read(path, X4)
    expected = np.full((5, 4), np.nan)
    expected[:, 3], expected[:, 1] = obs[:, 0], obs[:, 1]
    np.testing.assert_array_equal(data.y, expected)
    assert data.mask[:, [0, 2]].sum() == 0


def test_zarr_with_integer_components(tmp_path):
    t = 2.0 + np.arange(4) * 0.25
    ds = xr.Dataset(
        {"observations": (("time", "component"), np.arange(4.0)[:, None])},
        coords={"time": t, "component": np.array([0])},
    )
    path = tmp_path / "obs.zarr"
    ds.to_zarr(path, mode="w", consolidated=False)
    data = read(path, X4)
    assert data.y[:, 0].tolist() == [0.0, 1.0, 2.0, 3.0]
    assert data.mask[:, 1:].sum() == 0
    assert data.dt == 0.25 and data.t0 == 2.0


# --- the time grid ------------------------------------------------------------------------


def time_csv(tmp_path, times):
    rows = "".join(f"{repr(float(v))},1.0\n" for v in times)
    return write_text(tmp_path / "grid.csv", "time,x0\n" + rows)


def test_grid_with_float_rounding_passes(tmp_path):
    n = np.arange(2001)
    times = 0.02 * n  # not exactly 0.02 steps in binary
    assert len(set(np.diff(times).tolist())) > 1
    data = read(time_csv(tmp_path, times), X4)
    assert data.t.tobytes() == times.tobytes()
    assert data.dt == times[-1] / 2000
    cumulative = np.cumsum(np.full(2001, 0.02)) - 0.02  # accumulated rounding, about 1e-13
    assert np.abs(cumulative - times).max() > 1e-14
    read(time_csv(tmp_path, cumulative), X4)


def test_grid_tolerance_boundary(tmp_path):
    times = 100.0 + 0.02 * np.arange(50)
    near = times.copy()
    near[20] += 0.5e-9 * times[20]  # within 1e-9 * |t|
    read(time_csv(tmp_path, near), X4)
    off = times.copy()
    off[20] += 2e-9 * times[20]  # 2e-7, outside; 1e-5 of a step
    with pytest.raises(
        ValueError, match=r"grid\.csv: line 22, column 'time': time 100\.40000020\d* is off the uniform grid"
    ):
        read(time_csv(tmp_path, off), X4)


def test_grid_tolerance_is_absolute_below_one(tmp_path):
    times = 1e-3 * np.arange(10)
    off = times.copy()
    off[4] += 5e-10  # below 1e-9 * max(1, |t|) = 1e-9, though 1e-7 relative to t
    read(time_csv(tmp_path, off), X4)
    off[4] += 1e-9
    with pytest.raises(ValueError, match=r"line 6, .*expected 0\.004 \(n = 4, t0 = 0\.0, dt = 0\.001 from"):
        read(time_csv(tmp_path, off), X4)


def test_non_uniform_grid_names_row_expected_and_found(tmp_path):
    times = [0.0, 0.1, 0.2, 0.35, 0.4]
    # the first offending row is reported (n = 3), with what was expected there and found
    with pytest.raises(
        ValueError, match=r"line 5, column 'time': time 0\.35 is off .*expected 0\.3.*found a step of 0\.1499"
    ):
        read(time_csv(tmp_path, times), X4)


def test_time_not_increasing(tmp_path):
    with pytest.raises(
        ValueError,
        match=r"grid\.csv: line 4, column 'time': times must be strictly increasing, got 0\.1 after 0\.2",
    ):
        read(time_csv(tmp_path, [0.0, 0.2, 0.1, 0.3]), X4)
    with pytest.raises(ValueError, match=r"line 3, .*strictly increasing, got 0\.0 after 0\.0"):
        read(time_csv(tmp_path, [0.0, 0.0, 0.1]), X4)


def test_time_not_finite(tmp_path):
    path = write_text(tmp_path / "obs.csv", "time,x0\n0,1\ninf,2\n")
    with pytest.raises(
        ValueError, match=r"obs\.csv: line 3, column 'time': time must be a finite number, got 'inf'"
    ):
        read(path, X4)
    path = write_text(tmp_path / "obs.csv", "time,x0\n0,1\n,2\n1,3\n")
    with pytest.raises(ValueError, match=r"obs\.csv: line 3, column 'time': .*got an empty cell"):
        read(path, X4)


def test_fewer_than_two_rows(tmp_path):
    with pytest.raises(ValueError, match=r"obs\.csv: 1 time row\(s\), need at least 2"):
        read(write_text(tmp_path / "obs.csv", "time,x0\n0.0,1.0\n"), X4)
    with pytest.raises(ValueError, match=r"obs\.csv: 0 time row\(s\)"):
        read(write_text(tmp_path / "obs.csv", "time,x0\n"), X4)
    with pytest.raises(ValueError, match=r"obs\.csv: empty file"):
        read(write_text(tmp_path / "obs.csv", ""), X4)


# --- refusals: files and columns ------------------------------------------------------------


def test_missing_file_and_bad_suffix(tmp_path):
    with pytest.raises(ValueError, match=r"nope\.csv: no such file"):
        read(tmp_path / "nope.csv")
    path = write_text(tmp_path / "obs.txt", "time,x0\n")
    with pytest.raises(
        ValueError, match=r"obs\.txt: unsupported file type '\.txt' \(supported: \.csv, \.nc, \.zarr\)"
    ):
        read(path)


def test_unreadable_netcdf_and_zarr(tmp_path):
    path = write_text(tmp_path / "obs.nc", "time,x0\n0,1\n")
    with pytest.raises(ValueError, match=r"obs\.nc: cannot be opened as netCDF \(h5netcdf: .*; scipy: "):
        read(path)
    (tmp_path / "empty.zarr").mkdir()
    with pytest.raises(ValueError, match=r"empty\.zarr: cannot be opened as a zarr store"):
        read(tmp_path / "empty.zarr")


def test_unknown_column_is_a_component_index_outside_D(tmp_path):
    path = write_text(tmp_path / "obs.csv", "time,x0,x7\n0,1,2\n1,1,2\n")
    msg = "obs.csv: column 'x7' is not a component or input of the model (components: x0..x3; inputs: I_inj)"
    with pytest.raises(ValueError, match=re.escape(msg)):
        read(path, X4, ("I_inj",))
    path = write_text(tmp_path / "obs.csv", "time,V,Vm\n0,1,2\n1,1,2\n")
    msg = "column 'Vm' is not a component or input of the model (components: V, m, h, n; inputs: none)"
    with pytest.raises(ValueError, match=re.escape(msg)):
        read(path, HH)


def test_no_time_column(tmp_path):
    path = write_text(tmp_path / "obs.csv", "V,m\n0,1\n1,1\n")
    with pytest.raises(ValueError, match=r"obs\.csv: no 'time' column \(header: V, m\)"):
        read(path)


def test_duplicated_column(tmp_path):
    path = write_text(tmp_path / "obs.csv", "time,V,m,V\n0,1,2,3\n1,1,2,3\n")
    with pytest.raises(
        ValueError, match=r"obs\.csv: column 'V' appears twice in the header \(columns 2 and 4\)"
    ):
        read(path)


def test_non_numeric_cell_names_line_column_value(tmp_path):
    path = write_text(tmp_path / "obs.csv", "time,V\n0,1\n0.1,2\n0.2,1.5.3\n")
    with pytest.raises(ValueError, match=r"obs\.csv: line 4, column 'V': not a number: '1\.5\.3'"):
        read(path)


def test_ragged_row(tmp_path):
    path = write_text(tmp_path / "obs.csv", "time,V,m\n0,1,2\n0.1,2\n")
    with pytest.raises(ValueError, match=r"obs\.csv: line 3: 2 cells, but the header has 3 columns"):
        read(path)


def test_missing_input_column(tmp_path):
    path = write_text(tmp_path / "obs.csv", "time,V\n0,1\n0.1,2\n")
    with pytest.raises(
        ValueError, match=r"obs\.csv: no column 'I_inj': the model has input 'I_inj'.*\(header: time, V\)"
    ):
        read(path, HH, ("I_inj",))


@pytest.mark.parametrize("cell, shown", [("", "an empty cell"), ("nan", "'nan'"), ("-inf", "'-inf'")])
def test_input_not_finite_names_row_and_time(tmp_path, cell, shown):
    path = write_text(tmp_path / "obs.csv", f"time,V,I_inj\n0,1,0.5\n0.1,2,0.5\n0.2,3,{cell}\n")
    msg = "obs.csv: line 4 (time 0.2), column 'I_inj': an input must be a finite number at every time, got "
    msg += shown
    with pytest.raises(ValueError, match=re.escape(msg)):
        read(path, HH, ("I_inj",))


def test_infinite_observation(tmp_path):
    path = write_text(tmp_path / "obs.csv", "time,V,m\n0,1,2\n0.1,,inf\n")
    with pytest.raises(
        ValueError, match=r"obs\.csv: line 3 \(time 0\.1\), column 'm': observation 'inf' is not finite"
    ):
        read(path)


def test_no_observations(tmp_path):
    path = write_text(tmp_path / "obs.csv", "time,V,m\n0,,nan\n0.1,NaN,\n")
    with pytest.raises(ValueError, match=r"obs\.csv: no observations: every component value is empty or NaN"):
        read(path)
    path = write_text(tmp_path / "obs.csv", "time,I_inj\n0,1\n0.1,1\n")
    with pytest.raises(ValueError, match=r"obs\.csv: no observations: .*components in the file: none"):
        read(path, HH, ("I_inj",))


# --- refusals: netCDF / zarr layout ---------------------------------------------------------


def write_ds(tmp_path, ds, suffix=".nc"):
    path = tmp_path / f"obs{suffix}"
    if suffix == ".nc":
        ds.to_netcdf(path, engine="h5netcdf")
    else:
        ds.to_zarr(path, mode="w", consolidated=False)
    return path


def obs_ds(component, t=None, values=None):
    t = np.arange(3) * 0.5 if t is None else t
    values = np.ones((len(t), len(component))) if values is None else values
    return xr.Dataset(
        {"observations": (("time", "component"), values)}, coords={"time": t, "component": component}
    )


@pytest.mark.parametrize("suffix", [".nc", ".zarr"])
def test_integer_component_outside_D(tmp_path, suffix):
    path = write_ds(tmp_path, obs_ds(np.array([0, 4])), suffix)
    msg = f"obs{suffix}: component coordinate: index 4 is outside 0..3 (the model has D = 4 components)"
    with pytest.raises(ValueError, match=re.escape(msg)):
        read(path, X4)
    path = write_ds(tmp_path, obs_ds(np.array([-1])), suffix)
    with pytest.raises(ValueError, match=r"index -1 is outside 0\.\.3"):
        read(path, X4)


def test_unknown_component_name(tmp_path):
    path = write_ds(tmp_path, obs_ds(np.array(["V", "Ca"], dtype=object)))
    with pytest.raises(
        ValueError,
        match=r"obs\.nc: component coordinate: 'Ca' is not a component of the model "
        r"\(components: V, m, h, n\)",
    ):
        read(path, HH)


def test_duplicated_component(tmp_path):
    path = write_ds(tmp_path, obs_ds(np.array([1, 1])))
    with pytest.raises(ValueError, match=r"obs\.nc: component coordinate: 1 appears twice"):
        read(path, X4)


def test_float_component_coordinate(tmp_path):
    path = write_ds(tmp_path, obs_ds(np.array([0.0, 1.0])))
    with pytest.raises(
        ValueError,
        match=r"obs\.nc: component coordinate must hold component names or integer indices, got 0\.0",
    ):
        read(path, X4)


def test_no_time_coordinate(tmp_path):
    ds = xr.Dataset({"observations": (("time", "component"), np.ones((3, 1)))}, coords={"component": [0]})
    with pytest.raises(
        ValueError, match=r"obs\.nc: no 'time' coordinate \(variables: observations, component\)"
    ):
        read(write_ds(tmp_path, ds), X4)


def test_no_component_coordinate(tmp_path):
    ds = xr.Dataset(
        {"observations": (("time", "component"), np.ones((3, 1)))}, coords={"time": [0.0, 1.0, 2.0]}
    )
    with pytest.raises(ValueError, match=r"obs\.nc: variable 'observations' has no 'component' coordinate"):
        read(write_ds(tmp_path, ds), X4)


def test_unknown_data_variable(tmp_path):
    ds = obs_ds(np.array([0])).assign(I_ext=("time", np.zeros(3)))
    with pytest.raises(
        ValueError,
        match=r"obs\.nc: data variable 'I_ext' is neither 'observations' nor an input of the model "
        r"\(components: x0\.\.x3; inputs: I_inj\)",
    ):
        read(write_ds(tmp_path, ds), X4, ("I_inj",))


def test_netcdf_missing_and_non_finite_input(tmp_path):
    ds = obs_ds(np.array([0]))
    with pytest.raises(ValueError, match=r"obs\.nc: no variable 'I_inj': the model has input 'I_inj'"):
        read(write_ds(tmp_path, ds), X4, ("I_inj",))
    ds = ds.assign(I_inj=("time", np.array([0.0, np.nan, 1.0])))
    msg = (
        "obs.nc: time index 1 (time 0.5), variable 'I_inj': an input must be a finite number at every time, "
    )
    msg += "got nan"
    with pytest.raises(ValueError, match=re.escape(msg)):
        read(write_ds(tmp_path, ds), X4, ("I_inj",))


def test_netcdf_inf_observation_and_grid(tmp_path):
    values = np.array([[1.0], [np.inf], [2.0]])
    path = write_ds(tmp_path, obs_ds(np.array(["m"], dtype=object), values=values))
    msg = "obs.nc: time index 1 (time 0.5), variable 'observations', component 'm': "
    msg += "observation inf is not finite"
    with pytest.raises(ValueError, match=re.escape(msg)):
        read(path, HH)
    path = write_ds(tmp_path, obs_ds(np.array([0]), t=np.array([0.0, 0.5, 1.0, 1.6, 2.0])))
    with pytest.raises(
        ValueError, match=r"obs\.nc: time index 3, coordinate 'time': time 1\.6 is off the uniform grid"
    ):
        read(path, X4)


def test_netcdf_no_observations(tmp_path):
    path = write_ds(tmp_path, obs_ds(np.array([0, 2]), values=np.full((3, 2), np.nan)))
    with pytest.raises(ValueError, match=r"obs\.nc: no observations: .*components in the file: x0, x2"):
        read(path, X4)


# --- writers refuse what would not read back --------------------------------------------------


def test_writer_refuses_nan_where_observed(tmp_path):
    t, y, mask, u = twin()
    y[3, 0], mask[3, 0] = np.nan, True
    with pytest.raises(ValueError, match=r"obs\.csv: y\[3, 0\] = nan is not finite"):
        write_csv(tmp_path / "obs.csv", t, y, mask, u, component_names=HH, input_names=("I_inj",))
    assert not (tmp_path / "obs.csv").exists()


def test_writer_refuses_wrong_shapes(tmp_path):
    t, y, mask, u = twin()
    with pytest.raises(ValueError, match=r"obs\.nc: y must have shape \(N, D\) = \(40, 3\), got \(40, 4\)"):
        write_netcdf(tmp_path / "obs.nc", t, y, mask, u, component_names=HH[:3], input_names=("I_inj",))
    with pytest.raises(
        ValueError, match=r"obs\.zarr: inputs must have shape \(N, U\) = \(40, 0\), got \(40, 1\)"
    ):
        write_zarr(tmp_path / "obs.zarr", t, y, mask, u, component_names=HH)


def test_write_zarr_does_not_overwrite_other_directories(tmp_path):
    t, y, mask, u = twin()
    (tmp_path / "mine.zarr").mkdir()
    (tmp_path / "mine.zarr" / "notes.txt").write_text("keep")
    with pytest.raises(ValueError, match=r"mine\.zarr: exists and is not a zarr store"):
        write_zarr(tmp_path / "mine.zarr", t, y, mask, u, component_names=HH, input_names=("I_inj",))
    assert (tmp_path / "mine.zarr" / "notes.txt").read_text() == "keep"


def test_grid_step_is_the_decimal_the_grid_was_written_from(tmp_path):
    """0.05 * n read back gives dt == 0.05 exactly (so a twin written to a file samples
    bit-identically); a step with no short decimal within the tolerance is estimated."""
    t = 0.05 * np.arange(121)
    y = np.ones((121, 1))
    write_csv(tmp_path / "a.csv", t, y, y > 0, np.zeros((121, 0)), component_names=("x0",))
    assert read_observations(tmp_path / "a.csv", component_names=("x0",)).dt == 0.05
    t2 = 1e6 + np.pi * 1e-3 * np.arange(11)  # no short decimal: a rounding of the estimate at most
    write_csv(tmp_path / "b.csv", t2, y[:11], y[:11] > 0, np.zeros((11, 0)), component_names=("x0",))
    estimate = (t2[-1] - t2[0]) / 10
    assert abs(read_observations(tmp_path / "b.csv", component_names=("x0",)).dt - estimate) <= 1e-12 * estimate
