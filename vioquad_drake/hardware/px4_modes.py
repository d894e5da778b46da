"""PX4's flight modes as MAVLink carries them: HEARTBEAT.custom_mode = (sub << 24) | (main << 16)
(PX4 `px4_custom_mode.h`), and the names `VehicleStatus.mode` reports."""

MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD, MAIN_STABILIZED = \
    1, 2, 3, 4, 5, 6, 7
SUB_AUTO_READY, SUB_AUTO_TAKEOFF, SUB_AUTO_LOITER, SUB_AUTO_MISSION, SUB_AUTO_RTL, \
    SUB_AUTO_LAND = 1, 2, 3, 4, 5, 6
SUB_AUTO_PRECLAND = 9

MODE_NAMES = {
    (MAIN_MANUAL, 0): "manual", (MAIN_ALTCTL, 0): "altitude", (MAIN_POSCTL, 0): "position",
    (MAIN_ACRO, 0): "acro", (MAIN_OFFBOARD, 0): "offboard", (MAIN_STABILIZED, 0): "stabilized",
    (MAIN_AUTO, SUB_AUTO_READY): "ready", (MAIN_AUTO, SUB_AUTO_TAKEOFF): "takeoff",
    (MAIN_AUTO, SUB_AUTO_LOITER): "hold", (MAIN_AUTO, SUB_AUTO_MISSION): "mission",
    (MAIN_AUTO, SUB_AUTO_RTL): "rtl", (MAIN_AUTO, SUB_AUTO_LAND): "land",
    (MAIN_AUTO, SUB_AUTO_PRECLAND): "precland",
}
NAME_TO_MODE = {name: mode for mode, name in MODE_NAMES.items()}


def encode(main: int, sub: int = 0) -> int:
    return ((sub & 0xFF) << 24) | ((main & 0xFF) << 16)


def decode(custom_mode: int) -> tuple:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def mode_name(custom_mode: int) -> str:
    main, sub = decode(custom_mode)
    if main != MAIN_AUTO:
        sub = 0
    return MODE_NAMES.get((main, sub), f"px4_{main}_{sub}")


def custom_mode_of(name: str) -> int:
    if name not in NAME_TO_MODE:
        raise ValueError(f"unknown PX4 mode {name!r} (known: {sorted(NAME_TO_MODE)})")
    return encode(*NAME_TO_MODE[name])
