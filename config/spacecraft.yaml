# Default spacecraft of thermal_piml_ros (SPEC section 3). SI units throughout.
# Body frame: +Z nadir, +X velocity, +Y orbit normal. Nadir-pointing attitude.
# Materials from the paper's "Spacecraft Properties" table; geometry is ours.
name: default_smallsat
materials:
  main:          {emissivity: 0.82, absorptivity: 0.45, specific_heat: 896.0,
                  conductivity: 167.0, density: 2700.0, thickness: 0.01}
  optical_bench: {emissivity: 0.92, absorptivity: 0.17, specific_heat: 1100.0,
                  conductivity: 32.0, density: 1660.0, thickness: 0.002}
  protrusion:    {emissivity: 0.92, absorptivity: 0.17, specific_heat: 1100.0,
                  conductivity: 32.0, density: 1660.0, thickness: 0.002}
  gimbal:        {emissivity: 0.92, absorptivity: 0.17, specific_heat: 502.0,
                  conductivity: 7.2, density: 4429.0, thickness: 0.002}
  solar_array:   {emissivity: 0.92, absorptivity: 0.17, specific_heat: 920.0,
                  conductivity: 1.7, density: 72.0, thickness: 0.013}
surfaces:
  # Box 1.0 (x) x 0.8 (y) x 0.8 (z) centred at the origin; faces radiate outwards (u x v).
  - {name: main_1, type: rectangle, material: main, origin: [0.5, -0.4, -0.4],
     u: [0.0, 0.8, 0.0], v: [0.0, 0.0, 0.8], sides: 1}          # +X
  - {name: main_2, type: rectangle, material: main, origin: [-0.5, -0.4, -0.4],
     u: [0.0, 0.0, 0.8], v: [0.0, 0.8, 0.0], sides: 1}          # -X
  - {name: main_3, type: rectangle, material: main, origin: [-0.5, 0.4, -0.4],
     u: [0.0, 0.0, 0.8], v: [1.0, 0.0, 0.0], sides: 1}          # +Y
  - {name: main_4, type: rectangle, material: main, origin: [-0.5, -0.4, -0.4],
     u: [1.0, 0.0, 0.0], v: [0.0, 0.0, 0.8], sides: 1}          # -Y
  - {name: main_5, type: rectangle, material: main, origin: [-0.5, -0.4, -0.4],
     u: [0.0, 0.8, 0.0], v: [1.0, 0.0, 0.0], sides: 1}          # -Z (zenith)
  - {name: optical_bench, type: rectangle, material: optical_bench, origin: [-0.5, -0.4, 0.4],
     u: [1.0, 0.0, 0.0], v: [0.0, 0.8, 0.0], sides: 1}          # +Z (nadir)
  - {name: solar_array_1, type: rectangle, material: solar_array, origin: [-0.4, 0.7, 0.0],
     u: [0.8, 0.0, 0.0], v: [0.0, 1.2, 0.0], sides: 2}
  - {name: solar_array_2, type: rectangle, material: solar_array, origin: [-0.4, -1.9, 0.0],
     u: [0.8, 0.0, 0.0], v: [0.0, 1.2, 0.0], sides: 2}
  - {name: protrusion, type: cylinder, material: protrusion, base: [0.0, 0.0, 0.4],
     axis: [0.0, 0.0, 0.4], radius: 0.10}
  - {name: gimbal_1, type: cylinder, material: gimbal, base: [0.0, 0.4, 0.0],
     axis: [0.0, 0.3, 0.0], radius: 0.05}
  - {name: gimbal_2, type: cylinder, material: gimbal, base: [0.0, -0.4, 0.0],
     axis: [0.0, -0.3, 0.0], radius: 0.05}
node_limits: {dense: 10, min: 2, max: 10, kappa_lower: 38, kappa_upper: 306}
solver: {dt: 0.1, horizon: 50.0, sink_temperature: 2.7}
environment: {altitude_km: 500.0, solar_constant: 1361.0, albedo: 0.30,
              earth_ir: 237.0, earth_radius_km: 6371.0}
