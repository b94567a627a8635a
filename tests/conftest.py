"""Test-wide settings.

Textual's Pilot waits after every key press (twice) and every pause() until the process is "idle":
less than 1 ms of CPU in a 20 ms sleep, else up to 1 s. The console is never that idle while its
telemetry timer redraws the home screen at 15 Hz and the engine's worker ticks at 50 Hz (~30 % of
a core at rest), so every key press waited ~2 s for nothing (the calibration wizard test: 62 s ->
22 s). Tests wait for what they need with bounded conditions (shakebot_tui.ui.testing.wait_for,
on_screen, run_virtual); here "idle" means under half a core. (textual is pinned in
pyproject.toml; textual._wait.SLEEP_IDLE is read on every call.)"""

import textual._wait

textual._wait.SLEEP_IDLE = textual._wait.SLEEP_GRANULARITY / 2
