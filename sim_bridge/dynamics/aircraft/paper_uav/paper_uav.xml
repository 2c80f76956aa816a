<?xml version="1.0"?>
<!--
  The paper's fixed-wing UAV as a JSBSim airframe (6-DOF, rigid body, no engine model).

  Mass and inertia (the paper): take-off mass 28.875 kg, Ix 4.427, Iy 5.395,
  Iz 9.361 kg m^2; Ixz = 0 because the paper gives none (the Aerosonde's Ixz,
  0.1204 kg m^2, scaled by the rule below would be ~0.55 kg m^2, a 12 % coupling
  term we do not invent). CG, aerodynamic reference point and thrust line all at
  the structural origin: the coefficients below are about the CG.

  Aerodynamics: the Aerosonde coefficient set of R. W. Beard and T. W. McLain,
  "Small Unmanned Aircraft: Theory and Practice", Princeton University Press,
  2012, Appendix E (Table E.2) with the force and moment models of section 4.2:
    lift   (4.2.1): CL(alpha) = (1 - sigma) (CL0 + CLalpha alpha)
                                     + sigma 2 sign(alpha) sin^2(alpha) cos(alpha),
           sigma(alpha) = (1 + e^(-M(alpha-alpha0)) + e^(M(alpha+alpha0)))
                          / ((1 + e^(-M(alpha-alpha0))) (1 + e^(M(alpha+alpha0)))),
           plus CLq q c/2V + CLde de;
    drag   (4.2.1, parabolic polar): CD(alpha) = CDp + (CL0 + CLalpha alpha)^2 / (pi e AR),
           plus CDq q c/2V + CDde de;
    pitching moment (4.2.1), side force, rolling and yawing moments (4.2.2): linear in
           beta, p b/2V, q c/2V, r b/2V and the deflections.
  Values (non-dimensional, per rad): CL0 0.28, CLalpha 3.45, CLq 0, CLde -0.36;
  CDp 0.0437, CDq 0, CDde 0, e 0.9; Cm0 -0.02338, Cmalpha -0.38, Cmq -3.6,
  Cmde -0.5; M 50, alpha0 0.4712; CYbeta -0.98, CYp 0, CYr 0, CYda 0,
  CYdr -0.17; Clbeta -0.12, Clp -0.26, Clr 0.14, Clda 0.08, Cldr 0.105;
  Cnbeta 0.25, Cnp 0.022, Cnr -0.35, Cnda 0.06, Cndr -0.032.
  They are kept as published, including the book's quirks (CLde < 0, so trailing
  edge up adds lift; Cnda > 0, proverse aileron yaw; a weak rudder, Cndr/Cnbeta
  = 0.13). The published CLmax of this lift model is 1.63 at alpha ~23.5 deg
  (elevator held at zero); trimmed with the elevator (CLde < 0) it reaches ~1.76.

  Geometry, scaled from the Aerosonde (13.5 kg, S 0.55 m^2, b 2.8956 m,
  c 0.18994 m) to the 28.875 kg aircraft by keeping the wing loading, so the
  same CL flies the same airspeed (CL = 0.66 at 25 m/s at the 488 m origin):
    k = 28.875 / 13.5 = 2.1389;  S = 0.55 k = 1.1764 m^2;
    b = 2.8956 sqrt(k) = 4.2348 m;  c = 0.18994 sqrt(k) = 0.27779 m
  (aspect ratio 15.24 unchanged, so pi e AR = 43.10 in the drag polar).

  Sign conventions (Beard and McLain's, kept so the coefficients apply as
  published): positive aileron rolls right wing down (Clda > 0); positive
  elevator is trailing edge down and pitches nose down (Cmde < 0); positive
  rudder yaws nose left (Cndr < 0).

  Controls: fcs/aileron-cmd-norm, fcs/elevator-cmd-norm, fcs/rudder-cmd-norm
  in [-1, 1] (1 = full travel, 25 deg), fcs/throttle-cmd in [0, 1]. Each surface
  has a servo: first-order lag of 25 ms (lag 40 /s), rate limit 250 deg/s,
  travel +-25 deg; the motor a first-order lag of 0.1 s. The positions are
  fcs/aileron-pos-rad, fcs/elevator-pos-rad, fcs/rudder-pos-rad,
  fcs/throttle-pos.

  Propulsion: an electric motor and propeller as one body-axis force through the
  CG (external_reactions, no engine object, no torque), thrust
    T = throttle * min(T_static, P / V),  T_static = 150 N, P = 2500 W
  (thrust power: power-limited above 16.7 m/s, so full throttle at 25 m/s gives
  100 N, 4.4 times the 22.5 N of trimmed drag; idle gives no thrust and no
  windmilling drag). Beard and McLain's own propeller law
  (0.5 rho S_prop C_prop ((k_motor dt)^2 - V^2), S_prop scaled with the wing)
  was not used: for this aircraft it makes ~1.7 kN of static thrust, a throttle
  gain that is quadratic and steep around trim (0.33), and ~160 N of braking at
  idle.
-->
<fdm_config name="paper_uav" version="2.0" release="BETA"
            xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
            xsi:noNamespaceSchemaLocation="http://jsbsim.sourceforge.net/JSBSim.xsd">

  <fileheader>
    <author>companion sim_bridge</author>
    <description>The paper's 28.875 kg UAV with the scaled Aerosonde aerodynamics of
      Beard and McLain (2012), Appendix E.</description>
    <reference refID="BeardMcLain2012" author="R. W. Beard, T. W. McLain"
               title="Small Unmanned Aircraft: Theory and Practice" date="2012"/>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 1.176389 </wingarea>
    <wingspan unit="M"> 4.234798 </wingspan>
    <chord unit="M"> 0.277786 </chord>
    <htailarea unit="M2"> 0.0 </htailarea>
    <htailarm unit="M"> 0.0 </htailarm>
    <vtailarea unit="M2"> 0.0 </vtailarea>
    <vtailarm unit="M"> 0.0 </vtailarm>
    <location name="AERORP" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
    <location name="VRP" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
  </metrics>

  <mass_balance>
    <ixx unit="KG*M2"> 4.427 </ixx>
    <iyy unit="KG*M2"> 5.395 </iyy>
    <izz unit="KG*M2"> 9.361 </izz>
    <ixy unit="KG*M2"> 0.0 </ixy>
    <ixz unit="KG*M2"> 0.0 </ixz>
    <iyz unit="KG*M2"> 0.0 </iyz>
    <emptywt unit="KG"> 28.875 </emptywt>
    <location name="CG" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
  </mass_balance>

  <!-- Skids below the CG, only so that a landing does not fall through the ground. -->
  <ground_reactions>
    <contact type="STRUCTURE" name="NOSE">
      <location unit="M"> <x> -0.6 </x> <y> 0.0 </y> <z> -0.25 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 8000.0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 800.0 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEFT_SKID">
      <location unit="M"> <x> 0.4 </x> <y> -0.5 </y> <z> -0.25 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 8000.0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 800.0 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_SKID">
      <location unit="M"> <x> 0.4 </x> <y> 0.5 </y> <z> -0.25 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 8000.0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 800.0 </damping_coeff>
    </contact>
  </ground_reactions>

  <external_reactions>
    <!-- Declared here: the flight control below writes it, the thrust reads it. -->
    <property> fcs/throttle-pos </property>
    <force name="thrust" frame="BODY">
      <!-- T [lbf] = throttle * min(150 N, 2500 W / V): 33.7213 lbf, 1843.905 ft lbf/s. -->
      <function>
        <product>
          <property> fcs/throttle-pos </property>
          <min>
            <value> 33.7213 </value>
            <quotient>
              <value> 1843.905 </value>
              <max> <property> velocities/vt-fps </property> <value> 1.0 </value> </max>
            </quotient>
          </min>
        </product>
      </function>
      <location unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
      <direction> <x> 1.0 </x> <y> 0.0 </y> <z> 0.0 </z> </direction>
    </force>
  </external_reactions>

  <flight_control name="paper_uav servos">
    <property> fcs/throttle-cmd </property>

    <channel name="Roll">
      <pure_gain name="fcs/aileron-cmd-rad">
        <input> fcs/aileron-cmd-norm </input>
        <gain> 0.436332 </gain>
      </pure_gain>
      <actuator name="fcs/aileron-servo">
        <input> fcs/aileron-cmd-rad </input>
        <lag> 40.0 </lag>
        <rate_limit> 4.363323 </rate_limit>
        <clipto> <min> -0.436332 </min> <max> 0.436332 </max> </clipto>
        <output> fcs/aileron-pos-rad </output>
      </actuator>
    </channel>

    <channel name="Pitch">
      <pure_gain name="fcs/elevator-cmd-rad">
        <input> fcs/elevator-cmd-norm </input>
        <gain> 0.436332 </gain>
      </pure_gain>
      <actuator name="fcs/elevator-servo">
        <input> fcs/elevator-cmd-rad </input>
        <lag> 40.0 </lag>
        <rate_limit> 4.363323 </rate_limit>
        <clipto> <min> -0.436332 </min> <max> 0.436332 </max> </clipto>
        <output> fcs/elevator-pos-rad </output>
      </actuator>
    </channel>

    <channel name="Yaw">
      <pure_gain name="fcs/rudder-cmd-rad">
        <input> fcs/rudder-cmd-norm </input>
        <gain> 0.436332 </gain>
      </pure_gain>
      <actuator name="fcs/rudder-servo">
        <input> fcs/rudder-cmd-rad </input>
        <lag> 40.0 </lag>
        <rate_limit> 4.363323 </rate_limit>
        <clipto> <min> -0.436332 </min> <max> 0.436332 </max> </clipto>
        <output> fcs/rudder-pos-rad </output>
      </actuator>
    </channel>

    <channel name="Motor">
      <actuator name="fcs/motor">
        <input> fcs/throttle-cmd </input>
        <lag> 10.0 </lag>
        <clipto> <min> 0.0 </min> <max> 1.0 </max> </clipto>
        <output> fcs/throttle-pos </output>
      </actuator>
    </channel>
  </flight_control>

  <aerodynamics>
    <!-- Beard and McLain's blending function sigma(alpha) (M 50, alpha0 0.4712). -->
    <function name="aero/bm/sigma">
      <quotient>
        <sum>
          <value> 1.0 </value>
          <exp> <product> <value> -50.0 </value>
            <difference> <property> aero/alpha-rad </property> <value> 0.4712 </value> </difference>
          </product> </exp>
          <exp> <product> <value> 50.0 </value>
            <sum> <property> aero/alpha-rad </property> <value> 0.4712 </value> </sum>
          </product> </exp>
        </sum>
        <product>
          <sum>
            <value> 1.0 </value>
            <exp> <product> <value> -50.0 </value>
              <difference> <property> aero/alpha-rad </property> <value> 0.4712 </value> </difference>
            </product> </exp>
          </sum>
          <sum>
            <value> 1.0 </value>
            <exp> <product> <value> 50.0 </value>
              <sum> <property> aero/alpha-rad </property> <value> 0.4712 </value> </sum>
            </product> </exp>
          </sum>
        </product>
      </quotient>
    </function>

    <!-- The attached-flow lift, CL0 + CLalpha alpha; it also sets the induced drag. -->
    <function name="aero/bm/CL-linear">
      <sum>
        <value> 0.28 </value>
        <product> <value> 3.45 </value> <property> aero/alpha-rad </property> </product>
      </sum>
    </function>

    <axis name="LIFT">
      <function name="aero/force/lift-alpha">
        <description> Lift due to alpha: linear blended into the flat plate </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <sum>
            <product>
              <difference> <value> 1.0 </value> <property> aero/bm/sigma </property> </difference>
              <property> aero/bm/CL-linear </property>
            </product>
            <product>
              <property> aero/bm/sigma </property>
              <value> 2.0 </value>
              <sign> <property> aero/alpha-rad </property> </sign>
              <sin> <property> aero/alpha-rad </property> </sin>
              <sin> <property> aero/alpha-rad </property> </sin>
              <cos> <property> aero/alpha-rad </property> </cos>
            </product>
          </sum>
        </product>
      </function>
      <function name="aero/force/lift-elevator">
        <description> Lift due to elevator, CLde -0.36 </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <value> -0.36 </value>
          <property> fcs/elevator-pos-rad </property>
        </product>
      </function>
    </axis>

    <axis name="DRAG">
      <function name="aero/force/drag-polar">
        <description> Parabolic polar: CDp + (CL0 + CLalpha alpha)^2 / (pi e AR) </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <sum>
            <value> 0.0437 </value>
            <quotient>
              <pow> <property> aero/bm/CL-linear </property> <value> 2.0 </value> </pow>
              <value> 43.1029 </value>
            </quotient>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/force/side-beta">
        <description> Side force due to beta, CYbeta -0.98 </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <value> -0.98 </value>
          <property> aero/beta-rad </property>
        </product>
      </function>
      <function name="aero/force/side-rudder">
        <description> Side force due to rudder, CYdr -0.17 </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <value> -0.17 </value>
          <property> fcs/rudder-pos-rad </property>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/moment/roll-beta">
        <description> Clbeta -0.12 </description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> -0.12 </value> <property> aero/beta-rad </property>
        </product>
      </function>
      <function name="aero/moment/roll-p">
        <description> Clp -0.26, roll damping </description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> -0.26 </value> <property> aero/bi2vel </property>
          <property> velocities/p-aero-rad_sec </property>
        </product>
      </function>
      <function name="aero/moment/roll-r">
        <description> Clr 0.14 </description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> 0.14 </value> <property> aero/bi2vel </property>
          <property> velocities/r-aero-rad_sec </property>
        </product>
      </function>
      <function name="aero/moment/roll-aileron">
        <description> Clda 0.08 </description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> 0.08 </value> <property> fcs/aileron-pos-rad </property>
        </product>
      </function>
      <function name="aero/moment/roll-rudder">
        <description> Cldr 0.105 </description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> 0.105 </value> <property> fcs/rudder-pos-rad </property>
        </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/pitch-zero">
        <description> Cm0 -0.02338 </description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <value> -0.02338 </value>
        </product>
      </function>
      <function name="aero/moment/pitch-alpha">
        <description> Cmalpha -0.38 </description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <value> -0.38 </value> <property> aero/alpha-rad </property>
        </product>
      </function>
      <function name="aero/moment/pitch-q">
        <description> Cmq -3.6, pitch damping </description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <value> -3.6 </value> <property> aero/ci2vel </property>
          <property> velocities/q-aero-rad_sec </property>
        </product>
      </function>
      <function name="aero/moment/pitch-elevator">
        <description> Cmde -0.5 </description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <value> -0.5 </value> <property> fcs/elevator-pos-rad </property>
        </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/moment/yaw-beta">
        <description> Cnbeta 0.25, weathercock stability </description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> 0.25 </value> <property> aero/beta-rad </property>
        </product>
      </function>
      <function name="aero/moment/yaw-p">
        <description> Cnp 0.022 </description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> 0.022 </value> <property> aero/bi2vel </property>
          <property> velocities/p-aero-rad_sec </property>
        </product>
      </function>
      <function name="aero/moment/yaw-r">
        <description> Cnr -0.35, yaw damping </description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> -0.35 </value> <property> aero/bi2vel </property>
          <property> velocities/r-aero-rad_sec </property>
        </product>
      </function>
      <function name="aero/moment/yaw-aileron">
        <description> Cnda 0.06 </description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> 0.06 </value> <property> fcs/aileron-pos-rad </property>
        </product>
      </function>
      <function name="aero/moment/yaw-rudder">
        <description> Cndr -0.032 </description>
        <product>
          <property> aero/qbar-psf </property> <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <value> -0.032 </value> <property> fcs/rudder-pos-rad </property>
        </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
