<?xml version="1.0"?>
<!-- The mrseat MAVLink dialect: common.xml (pymavlink's copy; `mrseat codegen` stages it next to this file)
     plus the seat controller's telemetry. `mrseat codegen` turns it into firmware/gen/mavlink/ (mavgen, wire
     protocol 2.0, language C); host/mrseat/link/mavlink.py generates the Python dialect from it.
     The enums mirror firmware/core/mrs_core.h (mrs_mode_t, mrs_scheme_t, mrs_v0_source_t, MRS_FAULT_*);
     tests/link checks them against host/mrseat/control/core.py.
     Message id range of this dialect: 42100 - 42109 (free in pymavlink's dialects: icarous has 42000 - 42099). -->
<mavlink>
  <include>common.xml</include>
  <dialect>42</dialect>
  <enums>
    <enum name="MRSEAT_MODE">
      <description>Controller mode (mrs_mode_t).</description>
      <entry value="0" name="MRSEAT_MODE_BOOT"><description>Starting: waiting for the first sensor data.</description></entry>
      <entry value="1" name="MRSEAT_MODE_ARMED"><description>Armed, waiting for an impact.</description></entry>
      <entry value="2" name="MRSEAT_MODE_STROKING"><description>Impact: the absorber strokes under control.</description></entry>
      <entry value="3" name="MRSEAT_MODE_SETTLED"><description>The stroke has stopped.</description></entry>
      <entry value="4" name="MRSEAT_MODE_FAULT"><description>A critical fault: the fallback current is commanded.</description></entry>
    </enum>
    <enum name="MRSEAT_SCHEME">
      <description>Stroking-load scheme (mrs_scheme_t, parameter CTL_SCHEME).</description>
      <entry value="0" name="MRSEAT_SCHEME_PASSIVE"><description>No coil current.</description></entry>
      <entry value="1" name="MRSEAT_SCHEME_FIXED"><description>Fixed current CTL_FIXED_A.</description></entry>
      <entry value="2" name="MRSEAT_SCHEME_CSLC"><description>Constant stroking load by force feedback.</description></entry>
      <entry value="3" name="MRSEAT_SCHEME_OC"><description>Optimal control.</description></entry>
      <entry value="4" name="MRSEAT_SCHEME_TTC"><description>Time-to-contact from the lookup table.</description></entry>
      <entry value="5" name="MRSEAT_SCHEME_TTC_CLOSED"><description>Closed-loop time-to-contact.</description></entry>
    </enum>
    <enum name="MRSEAT_V0_SOURCE">
      <description>Where the drop velocity estimate came from (mrs_v0_source_t).</description>
      <entry value="0" name="MRSEAT_V0_NONE"><description>No estimate.</description></entry>
      <entry value="1" name="MRSEAT_V0_VEHICLE"><description>The vehicle's sink rate.</description></entry>
      <entry value="2" name="MRSEAT_V0_FREE_FALL"><description>Free-fall time of the seat accelerometer.</description></entry>
      <entry value="3" name="MRSEAT_V0_ONSET"><description>Stroke rate at impact onset.</description></entry>
    </enum>
    <enum name="MRSEAT_FAULT" bitmask="true">
      <description>Latched fault bits (MRS_FAULT_*).</description>
      <entry value="1" name="MRSEAT_FAULT_PARAM"><description>Parameter set out of range or CRC mismatch.</description></entry>
      <entry value="2" name="MRSEAT_FAULT_LUT"><description>Lookup table invalid.</description></entry>
      <entry value="4" name="MRSEAT_FAULT_LOAD"><description>Load cell NaN or out of range.</description></entry>
      <entry value="8" name="MRSEAT_FAULT_STROKE"><description>Stroke sensor NaN or out of range.</description></entry>
      <entry value="16" name="MRSEAT_FAULT_ACCEL"><description>Accelerometer NaN or out of range.</description></entry>
      <entry value="32" name="MRSEAT_FAULT_CURRENT"><description>Coil current sensor NaN or out of range.</description></entry>
      <entry value="64" name="MRSEAT_FAULT_STALE"><description>SENSORS not refreshed.</description></entry>
      <entry value="128" name="MRSEAT_FAULT_STALE_AUX"><description>SENSORS_AUX not refreshed.</description></entry>
      <entry value="256" name="MRSEAT_FAULT_FROZEN"><description>Load, or stroke under load, frozen while stroking.</description></entry>
      <entry value="512" name="MRSEAT_FAULT_VEHICLE"><description>VEHICLE message out of range (its data is ignored).</description></entry>
    </enum>
  </enums>
  <messages>
    <message id="42100" name="MRSEAT_STATUS">
      <description>Seat controller state, sent at 20 Hz: the core's outputs of the last control step and the CAN link counters.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Time since boot.</field>
      <field type="uint8_t" name="mode" enum="MRSEAT_MODE">Controller mode.</field>
      <field type="uint8_t" name="scheme" enum="MRSEAT_SCHEME">Stroking-load scheme in use.</field>
      <field type="uint16_t" name="faults" enum="MRSEAT_FAULT" display="bitmask">Latched fault bits.</field>
      <field type="uint8_t" name="v0_source" enum="MRSEAT_V0_SOURCE">Source of the drop velocity estimate.</field>
      <field type="float" name="v0_est" units="m/s">Drop velocity estimate.</field>
      <field type="float" name="mass_est" units="kg">Total mass used by the schemes.</field>
      <field type="float" name="current_cmd" units="A">Commanded coil current (after clamp and slew limit).</field>
      <field type="float" name="duty">H-bridge duty of the last COMMAND, -1 .. 1 (as sent on CAN).</field>
      <field type="uint32_t" name="steps">Control steps run since the node was (re)initialised.</field>
      <field type="uint32_t" name="rx_crc_errors">CAN frames dropped for a CRC mismatch since the node was (re)initialised.</field>
      <field type="uint32_t" name="rx_lost">CAN frames missing by the rolling counters since the node was (re)initialised.</field>
    </message>
  </messages>
</mavlink>
