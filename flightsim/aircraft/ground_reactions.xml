<?xml version="1.0"?>
<!--
  Where the F450 meets the ground, in place of the package's Gear.xml. That file
  has three wheels (BOGEY contacts) under the body and nothing else: a landed
  drone rolls on freely when a tether pulls it, and one pulled over falls
  through the ground, whose contact springs then launch it. Here every contact
  is STRUCTURE, with friction in every direction, and the body has contacts all
  round: four feet at the package's gear height (15.24 cm below the centre of
  gravity, world.toml's gear_height_m) with its springs and dampers, the four motors
  at the package's motor positions (Propulsion.xml), and the top of the frame.
  JSBSim's structural frame (x aft, y right, z up), in metres from the centre
  of gravity, which Mass.xml puts at the origin.
-->
<ground_reactions>
  <contact name="foot_front_left" type="STRUCTURE">
    <location unit="M"><x>-0.1016</x><y>-0.1016</y><z>-0.1524</z></location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.5</dynamic_friction>
    <spring_coeff unit="N/M">3000</spring_coeff>
    <damping_coeff unit="N/M/SEC">30</damping_coeff>
  </contact>
  <contact name="foot_front_right" type="STRUCTURE">
    <location unit="M"><x>-0.1016</x><y>0.1016</y><z>-0.1524</z></location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.5</dynamic_friction>
    <spring_coeff unit="N/M">3000</spring_coeff>
    <damping_coeff unit="N/M/SEC">30</damping_coeff>
  </contact>
  <contact name="foot_aft_left" type="STRUCTURE">
    <location unit="M"><x>0.1016</x><y>-0.1016</y><z>-0.1524</z></location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.5</dynamic_friction>
    <spring_coeff unit="N/M">3000</spring_coeff>
    <damping_coeff unit="N/M/SEC">30</damping_coeff>
  </contact>
  <contact name="foot_aft_right" type="STRUCTURE">
    <location unit="M"><x>0.1016</x><y>0.1016</y><z>-0.1524</z></location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.5</dynamic_friction>
    <spring_coeff unit="N/M">3000</spring_coeff>
    <damping_coeff unit="N/M/SEC">30</damping_coeff>
  </contact>
  <contact name="motor_front_left" type="STRUCTURE">
    <location unit="M"><x>-0.1651</x><y>-0.1651</y><z>0.025</z></location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.5</dynamic_friction>
    <spring_coeff unit="N/M">3000</spring_coeff>
    <damping_coeff unit="N/M/SEC">30</damping_coeff>
  </contact>
  <contact name="motor_front_right" type="STRUCTURE">
    <location unit="M"><x>-0.1651</x><y>0.1651</y><z>0.025</z></location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.5</dynamic_friction>
    <spring_coeff unit="N/M">3000</spring_coeff>
    <damping_coeff unit="N/M/SEC">30</damping_coeff>
  </contact>
  <contact name="motor_aft_left" type="STRUCTURE">
    <location unit="M"><x>0.1651</x><y>-0.1651</y><z>0.025</z></location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.5</dynamic_friction>
    <spring_coeff unit="N/M">3000</spring_coeff>
    <damping_coeff unit="N/M/SEC">30</damping_coeff>
  </contact>
  <contact name="motor_aft_right" type="STRUCTURE">
    <location unit="M"><x>0.1651</x><y>0.1651</y><z>0.025</z></location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.5</dynamic_friction>
    <spring_coeff unit="N/M">3000</spring_coeff>
    <damping_coeff unit="N/M/SEC">30</damping_coeff>
  </contact>
  <contact name="top" type="STRUCTURE">
    <location unit="M"><x>0.0</x><y>0.0</y><z>0.06</z></location>
    <static_friction>0.8</static_friction>
    <dynamic_friction>0.5</dynamic_friction>
    <spring_coeff unit="N/M">3000</spring_coeff>
    <damping_coeff unit="N/M/SEC">30</damping_coeff>
  </contact>
</ground_reactions>
