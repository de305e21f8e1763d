<?xml version="1.0"?>
<!--
  ArduCopter-style body-rate loop and X-quad mixer for the F450, run by JSBSim
  at the physics rate. The autopilot (flightsim/autopilot/autopilot.py) writes the rate
  targets, the collective throttle, the armed flag and the ATC_RAT_* gains into
  the ap/ properties; the outputs feed the F450's own ESC actuators
  (fcs/cmdEsc*_nd, see the package's Effectors.xml). Mixer signs follow the
  F450's own FlightControl.xml. Motor N's output, ap/motor-N-out (0..1, what
  SERVO_OUTPUT_RAW reports), scaled by sim/motor-N-mul (SIM_ENGINE_FAIL and
  SIM_ENGINE_MUL, flightsim/config/sim_params.py), is its ESC's command; N in ArduCopter's
  quad-X order: 1 front right, 2 aft left, 3 front left, 4 aft right. An autopilot
  outside (a real ArduCopter over ArduPilot's JSON physics interface,
  flightsim/sitl/ardupilot_json.py) drives the ESCs by ap/ext-motor-N (0..1) instead, with
  this one disarmed: its outputs are then 0.
-->
<system name="ardu-rate-mixer">
  <property value="0">ap/armed</property>
  <property value="0">ap/throttle</property>
  <property value="1">ap/rate-i-reset</property>
  <property value="0">ap/roll-rate-target-rps</property>
  <property value="0">ap/pitch-rate-target-rps</property>
  <property value="0">ap/yaw-rate-target-rps</property>
  <property value="0">ap/rat-rll-p</property>
  <property value="0">ap/rat-rll-i</property>
  <property value="0">ap/rat-rll-d</property>
  <property value="0">ap/rat-pit-p</property>
  <property value="0">ap/rat-pit-i</property>
  <property value="0">ap/rat-pit-d</property>
  <property value="0">ap/rat-yaw-p</property>
  <property value="0">ap/rat-yaw-i</property>
  <property value="0">ap/rat-yaw-d</property>
  <property value="1">sim/motor-1-mul</property>
  <property value="1">sim/motor-2-mul</property>
  <property value="1">sim/motor-3-mul</property>
  <property value="1">sim/motor-4-mul</property>
  <property value="0">ap/ext-motor-1</property>
  <property value="0">ap/ext-motor-2</property>
  <property value="0">ap/ext-motor-3</property>
  <property value="0">ap/ext-motor-4</property>

  <channel name="rate-loop">
    <summer name="ap/roll-rate-error-rps">
      <input>ap/roll-rate-target-rps</input>
      <input>-velocities/p-rad_sec</input>
    </summer>
    <pid name="ap/roll-out">
      <input>ap/roll-rate-error-rps</input>
      <kp>ap/rat-rll-p</kp>
      <ki>ap/rat-rll-i</ki>
      <kd>ap/rat-rll-d</kd>
      <trigger>ap/rate-i-reset</trigger>
      <clipto><min>-0.5</min><max>0.5</max></clipto>
    </pid>

    <summer name="ap/pitch-rate-error-rps">
      <input>ap/pitch-rate-target-rps</input>
      <input>-velocities/q-rad_sec</input>
    </summer>
    <pid name="ap/pitch-out">
      <input>ap/pitch-rate-error-rps</input>
      <kp>ap/rat-pit-p</kp>
      <ki>ap/rat-pit-i</ki>
      <kd>ap/rat-pit-d</kd>
      <trigger>ap/rate-i-reset</trigger>
      <clipto><min>-0.5</min><max>0.5</max></clipto>
    </pid>

    <summer name="ap/yaw-rate-error-rps">
      <input>ap/yaw-rate-target-rps</input>
      <input>-velocities/r-rad_sec</input>
    </summer>
    <pid name="ap/yaw-out">
      <input>ap/yaw-rate-error-rps</input>
      <kp>ap/rat-yaw-p</kp>
      <ki>ap/rat-yaw-i</ki>
      <kd>ap/rat-yaw-d</kd>
      <trigger>ap/rate-i-reset</trigger>
      <clipto><min>-0.5</min><max>0.5</max></clipto>
    </pid>
  </channel>

  <channel name="mixer">
    <fcs_function name="ap/motor-1-out">
      <function><product>
        <property>ap/armed</property>
        <min>
          <value>1</value>
          <max>
            <value>0</value>
            <sum>
              <property>ap/throttle</property>
              <product><value>-1</value><property>ap/roll-out</property></product>
              <property>ap/pitch-out</property>
              <property>ap/yaw-out</property>
            </sum>
          </max>
        </min>
      </product></function>
    </fcs_function>
    <fcs_function name="ap/motor-2-out">
      <function><product>
        <property>ap/armed</property>
        <min>
          <value>1</value>
          <max>
            <value>0</value>
            <sum>
              <property>ap/throttle</property>
              <property>ap/roll-out</property>
              <product><value>-1</value><property>ap/pitch-out</property></product>
              <property>ap/yaw-out</property>
            </sum>
          </max>
        </min>
      </product></function>
    </fcs_function>
    <fcs_function name="ap/motor-3-out">
      <function><product>
        <property>ap/armed</property>
        <min>
          <value>1</value>
          <max>
            <value>0</value>
            <sum>
              <property>ap/throttle</property>
              <property>ap/roll-out</property>
              <property>ap/pitch-out</property>
              <product><value>-1</value><property>ap/yaw-out</property></product>
            </sum>
          </max>
        </min>
      </product></function>
    </fcs_function>
    <fcs_function name="ap/motor-4-out">
      <function><product>
        <property>ap/armed</property>
        <min>
          <value>1</value>
          <max>
            <value>0</value>
            <sum>
              <property>ap/throttle</property>
              <product><value>-1</value><property>ap/roll-out</property></product>
              <product><value>-1</value><property>ap/pitch-out</property></product>
              <product><value>-1</value><property>ap/yaw-out</property></product>
            </sum>
          </max>
        </min>
      </product></function>
    </fcs_function>
    <fcs_function name="fcs/cmdEscFR_nd">
      <function><product>
        <sum>
          <property>ap/motor-1-out</property>
          <property>ap/ext-motor-1</property>
        </sum>
        <property>sim/motor-1-mul</property>
      </product></function>
    </fcs_function>
    <fcs_function name="fcs/cmdEscAL_nd">
      <function><product>
        <sum>
          <property>ap/motor-2-out</property>
          <property>ap/ext-motor-2</property>
        </sum>
        <property>sim/motor-2-mul</property>
      </product></function>
    </fcs_function>
    <fcs_function name="fcs/cmdEscFL_nd">
      <function><product>
        <sum>
          <property>ap/motor-3-out</property>
          <property>ap/ext-motor-3</property>
        </sum>
        <property>sim/motor-3-mul</property>
      </product></function>
    </fcs_function>
    <fcs_function name="fcs/cmdEscAR_nd">
      <function><product>
        <sum>
          <property>ap/motor-4-out</property>
          <property>ap/ext-motor-4</property>
        </sum>
        <property>sim/motor-4-mul</property>
      </product></function>
    </fcs_function>
  </channel>
</system>
