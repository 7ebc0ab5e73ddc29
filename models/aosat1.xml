<!--
  AOSAT-1, a 3U CubeSat centrifuge laboratory (Nallapu, Shah, Asphaug and
  Thangavelautham, "Attitude Control of the Asteroid Origins Satellite 1 (AOSAT 1)").

  Frame: the bus body frame B is the paper's geometric frame G. Origin at the
  geometric centre of the 34 x 10 x 10 cm bus, z along the long axis toward the
  payload end, x the spin axis. Lengths in m, masses in kg, SI throughout.

  Masses and z positions are the paper's Table 2 (all components at x = y = 0).
  The paper treats them as point masses, which makes its Jzz zero; here each is
  a box, plate or ring of plausible size (models/README.md lists them). Where
  Table 2 packs two components closer than their real sizes allow (battery,
  wheel and the lower boards), the boxes overlap. They are rigid parts of one
  body and never collide, so the overlap changes nothing but the picture.

  The world is ECI axes with its origin at the system centre of mass. There is
  no gravity: the orbit is propagated outside MuJoCo and only the tidal
  (gravity-gradient) forces act here (docs/physics.md section 2). The
  gravity vector is used only as the carrier of the magnetorquer torque, and
  every body's weight is compensated exactly (see the panels below).

  Collision filtering: only the payload chamber's walls (conaffinity 2) and the
  loose regolith particles (contype 2, conaffinity 2, added from code by
  aosat_mj.model) can touch. Everything else has contype = conaffinity = 0.
-->
<mujoco model="aosat1">
  <compiler angle="radian" autolimits="true" inertiafromgeom="auto"/>

  <!-- Integrator and timestep are set per run by the simulator. RK4: MuJoCo's
       Euler and implicit integrators diverge on a 35 rpm free tumble
       (docs/physics.md section 10; README, "Integrator and timestep"). Gravity is
       zero except as the carrier of the magnetorquer couples (see the panels below). -->
  <option timestep="0.01" integrator="RK4" gravity="0 0 0" density="0" viscosity="0"/>

  <custom>
    <!-- Blue Canyon RWP015 class wheel: 0.015 N m s at 6000 rpm (docs/physics.md section 6). -->
    <numeric name="rw_max_speed_rpm" data="6000"/>
    <numeric name="rw_momentum_capacity_nms" data="0.015"/>
    <!-- Regolith mass [kg], Table 2. -->
    <numeric name="regolith_mass_kg" data="0.25"/>
    <!-- Chamber inner volume [m], docs/physics.md section 1: x, y in [-4.5, 4.5] cm, z in [-5, 15] cm. -->
    <numeric name="chamber_inner_min_m" data="-0.045 -0.045 -0.05"/>
    <numeric name="chamber_inner_max_m" data="0.045 0.045 0.15"/>
  </custom>

  <default>
    <default class="part">
      <!-- Rigid bus parts: carry mass, never collide. -->
      <geom type="box" contype="0" conaffinity="0" group="1"/>
    </default>
    <default class="chamber_wall">
      <!-- Collides with particles only (they have contype 2). -->
      <geom type="box" contype="0" conaffinity="2" group="2" rgba="0.6 0.8 1 0.25"/>
    </default>
    <default class="board">
      <!-- PC/104-size board, 9 x 9 cm x 1.6 mm. -->
      <geom type="box" size="0.045 0.045 0.0008" mass="0.06" contype="0" conaffinity="0"
            group="1" rgba="0.1 0.5 0.2 1"/>
    </default>
  </default>

  <worldbody>
    <body name="bus" pos="0 0 0" gravcomp="1">
      <freejoint name="bus"/>

      <!-- Chassis, 1.15 kg (Table 2, z = 0): a thin-walled 10 x 10 x 34 cm square
           tube of 2 mm walls, the mass split equally between the four walls
           (their areas differ by 4 %). The wall mass includes rails, fasteners
           and harness, hence about 4.3 g/cm^3 of wall. -->
      <geom name="chassis_px" class="part" pos=" 0.048 0 0" size="0.001 0.049 0.17" mass="0.2875" rgba="0.7 0.7 0.7 0.3"/>
      <geom name="chassis_nx" class="part" pos="-0.048 0 0" size="0.001 0.049 0.17" mass="0.2875" rgba="0.7 0.7 0.7 0.3"/>
      <geom name="chassis_py" class="part" pos="0  0.048 0" size="0.047 0.001 0.17" mass="0.2875" rgba="0.7 0.7 0.7 0.3"/>
      <geom name="chassis_ny" class="part" pos="0 -0.048 0" size="0.047 0.001 0.17" mass="0.2875" rgba="0.7 0.7 0.7 0.3"/>

      <!-- The panels are bodies of their own, welded to the bus, because they carry
           the magnetorquer coils (TYVAK Intrepid: coils in the panels). The +x, +y and
           +z panels double as the coils' force couples, which MuJoCo evaluates at every
           integrator stage: the simulator sets the world "gravity" to s B_eci and offsets
           those panels' gravity compensation against the bus's, which gives exactly the
           torque m x B of a body-fixed dipole (aosat_mj.coils). Every body compensates
           its weight exactly (gravcomp 1) otherwise. The simulator fuses all welded
           bodies but those three into the bus (aosat_mj.model.build_model(fuse=True)). -->

      <!-- Side panels, 0.06 kg (Table 2, z = 0): 1 mm skins on the four long faces,
           0.015 kg each; the x and y coils. -->
      <body name="panel_px" pos=" 0.0495 0 0" gravcomp="1">
        <geom name="side_panel_px" class="part" size="0.0005 0.05 0.17" mass="0.015" rgba="0.15 0.2 0.5 0.3"/>
      </body>
      <body name="panel_nx" pos="-0.0495 0 0" gravcomp="1">
        <geom name="side_panel_nx" class="part" size="0.0005 0.05 0.17" mass="0.015" rgba="0.15 0.2 0.5 0.3"/>
      </body>
      <body name="panel_py" pos="0  0.0495 0" gravcomp="1">
        <geom name="side_panel_py" class="part" size="0.049 0.0005 0.17" mass="0.015" rgba="0.15 0.2 0.5 0.3"/>
      </body>
      <body name="panel_ny" pos="0 -0.0495 0" gravcomp="1">
        <geom name="side_panel_ny" class="part" size="0.049 0.0005 0.17" mass="0.015" rgba="0.15 0.2 0.5 0.3"/>
      </body>

      <!-- Top and bottom panels, 0.07 kg (Table 2, z = 0): 1 mm end plates at z = +-16.95 cm,
           0.035 kg each; the z coil. -->
      <body name="panel_pz" pos="0 0  0.1695" gravcomp="1">
        <geom name="top_panel" class="part" size="0.047 0.047 0.0005" mass="0.035" rgba="0.15 0.2 0.5 0.3"/>
      </body>
      <body name="panel_nz" pos="0 0 -0.1695" gravcomp="1">
        <geom name="bottom_panel" class="part" size="0.047 0.047 0.0005" mass="0.035" rgba="0.15 0.2 0.5 0.3"/>
      </body>

      <!-- Electronics stack (Table 2 masses and z). -->
      <geom name="breakout_board_1"         class="board" pos="0 0 -0.051"/>
      <geom name="daughter_board"           class="board" pos="0 0 -0.071"/>
      <geom name="main_computer"            class="board" pos="0 0 -0.076"/>
      <geom name="breakout_board_2"         class="board" pos="0 0 -0.096"/>
      <geom name="power_distribution_board" class="board" pos="0 0 -0.110"/>

      <!-- Battery, 0.29 kg at z = -14 cm (Table 2): 9 x 9 x 2 cm pack, 1.8 g/cm^3. -->
      <geom name="battery" class="part" pos="0 0 -0.14" size="0.045 0.045 0.01" mass="0.29" rgba="0.8 0.6 0.1 1"/>

      <!-- Camera, 0.21 kg at z = -2.5 cm (Table 2): 4 x 4 x 5 cm, spanning z = -5..0 cm at
           the chamber's -z end and looking along +z. Table 2 puts its centroid inside the
           chamber's inner volume, so it carries mass but is non-colliding: it must not
           block the particles (docs/physics.md section 1). -->
      <geom name="camera" class="part" pos="0 0 -0.025" size="0.02 0.02 0.025" mass="0.21" rgba="0.2 0.2 0.2 1"/>

      <!-- Reaction-wheel housing (stator, motor, electronics): 0.06 of the wheel's 0.12 kg
           (Table 2, z = -12 cm), RWP015 envelope 19 x 42 x 42 mm, axis along body x. -->
      <geom name="rw_housing" class="part" pos="0 0 -0.12" size="0.0095 0.021 0.021" mass="0.06" rgba="0.3 0.3 0.35 0.5"/>

      <!-- Sensor sites. The IMU gyro and the magnetometer sit on the main computer
           stack; the sun sensor on the -z end face, boresight along -z. -->
      <site name="gyro"         pos="0 0 -0.076" size="0.004" rgba="1 0 0 1"/>
      <site name="magnetometer" pos="0 0 -0.071" size="0.004" rgba="0 0 1 1"/>
      <site name="sun_sensor"   pos="0 0 -0.170" size="0.004" rgba="1 1 0 1" zaxis="0 0 -1"/>

      <body name="payload_chamber" pos="0 0 0.05" gravcomp="1">
        <!-- Payload chamber walls, 0.52 kg with centroid at z = +5 cm (Table 2). Inner volume
             x, y in [-4.5, 4.5] cm, z in [-5, 15] cm in B (docs/physics.md section 1), i.e.
             +-4.5, +-4.5, +-10 cm about this body. 2 mm walls: relative to the bus the grains
             move a few cm/s at most (3.8 cm/s peak in a 4 rpm spin-up), 0.4 mm per 10 ms
             contact step, far less than a wall or a grain radius (2-4 mm).
             Four side walls of 0.104 kg and two end walls of 0.052 kg: about equal
             areal density (186 and 88 cm^2). -->
        <geom name="chamber_px" class="chamber_wall" pos=" 0.046 0 0" size="0.001 0.047 0.1" mass="0.104"/>
        <geom name="chamber_nx" class="chamber_wall" pos="-0.046 0 0" size="0.001 0.047 0.1" mass="0.104"/>
        <geom name="chamber_py" class="chamber_wall" pos="0  0.046 0" size="0.045 0.001 0.1" mass="0.104"/>
        <geom name="chamber_ny" class="chamber_wall" pos="0 -0.046 0" size="0.045 0.001 0.1" mass="0.104"/>
        <geom name="chamber_pz" class="chamber_wall" pos="0 0  0.101" size="0.047 0.047 0.001" mass="0.052"/>
        <geom name="chamber_nz" class="chamber_wall" pos="0 0 -0.101" size="0.047 0.047 0.001" mass="0.052"/>
      </body>

      <body name="regolith_stowed" pos="0 0 0.14" gravcomp="1">
        <!-- Stowed regolith, 0.25 kg (Table 2) as a compact 9 x 9 x 2 cm block at the chamber's
             +z end, centre z = +14 cm (docs/physics.md section 1). aosat_mj.model replaces it
             with loose particles or a point mass. -->
        <geom name="regolith_block" class="part" size="0.045 0.045 0.01" mass="0.25" rgba="0.45 0.35 0.25 1"/>
      </body>

      <body name="rw_rotor" pos="0 0 -0.12" gravcomp="1">
        <!-- Rotor: the other 0.06 kg of the wheel. Axial inertia 2.39e-5 kg m^2 =
             0.015 N m s / (6000 rpm = 628.3 rad/s) (docs/physics.md section 6); as a thin
             ring m r^2 that is r = 2.0 cm, whose transverse inertia is m r^2 / 2. -->
        <inertial pos="0 0 0" mass="0.06" diaginertia="2.39e-5 1.195e-5 1.195e-5"/>
        <joint name="rw_hinge" type="hinge" axis="1 0 0"/>
        <geom name="rw_rim" type="cylinder" size="0.02 0.004" zaxis="1 0 0" contype="0" conaffinity="0"
              group="1" rgba="0.9 0.5 0.1 1"/>
        <!-- Marker, so that the wheel's turning shows. -->
        <geom name="rw_marker" type="box" pos="0 0 0.015" size="0.0045 0.002 0.004" contype="0"
              conaffinity="0" group="1" rgba="1 1 1 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Wheel motor: torque on the rotor about body x, +-4 mN m (RWP015 class, docs/physics.md
         section 6). The bus feels the reaction, the paper's tau_rw = -ctrl (Eq. 17). -->
    <motor name="rw_motor" joint="rw_hinge" gear="1" ctrlrange="-0.004 0.004"/>
  </actuator>

</mujoco>
