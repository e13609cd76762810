# The paper's 18 test objects (ARCHITECTURE §6), built from primitives with YCB sizes and masses.
#
# Source of every `listed_mm` and `mass_g`: shared/reference/biotac_ycb_contact_facts.md §2, a
# transcription of the official YCB object list ([S11] there; masses cross-checked with [S12],
# [S13]). `listed_mm` is the YCB listing as printed there (cylinders D x H). `size_mm` is the
# primitive built here in its upright rest pose: x, y on the table, z up. Anything that the
# reference marks ESTIMATE, or that it does not give, is named in `estimates`.
#
# Units in this file: millimetres and grams (as the YCB list); the loader converts to SI.
# Shapes (stages/objects/ycb_like.py builds them):
#   box          size_mm: [x, y, z]
#   cylinder     diameter, height
#   bottle       body: [x, y, z] box + a centred cylinder cap (cap_diameter, cap_height) on top
#   oval_bottle  body: [length, width, height] stadium prism (round ends along x) + centred cap
#   cup          rim_diameter, height, bottom_ratio (bottom / rim diameter), wall, base
#   bowl         profile: outer (r, z) points from the foot edge to the rim, height, wall, base
#   pitcher      diameter, height, wall, base, handle {reach, width, arm, bar, z_low, z_high}
#   chain        links, pitch, link_radius, end_gap, inner_radius, spacing
schema: vtgrasp.object_set/1
set: ycb-like
source: shared/reference/biotac_ycb_contact_facts.md §2 (YCB object list [S11])
objects:
  # ------------------------------------------------------------------ tall
  - name: pitcher
    display_name: pitcher
    ycb_id: 019_pitcher_base
    aliases: [YcbPitcherBase]
    category: tall
    mass_g: 178
    listed_mm: [108, 235]
    shape: pitcher
    size_mm:
      diameter: 108
      height: 235
      wall: 3
      base: 3
      handle: {reach: 40, width: 20, arm: 12, bar: 12, z_low: 60, z_high: 200}
    estimates: >-
      open thin-walled cylinder as the reference suggests (wall ~3 mm); base 3 mm; the handle
      (a C of three boxes on +x, 40 mm reach, 20 mm wide, arms at 60 and 200 mm) is not in the
      YCB list and adds 40 mm to the x extent
    rgba: [0.25, 0.45, 0.85, 1.0]
  - name: soft_scrub
    display_name: soft scrub
    ycb_id: 021_bleach_cleanser
    aliases: [YcbBleachCleanser]
    category: tall
    mass_g: 1131
    listed_mm: [250, 98, 65]
    shape: bottle
    size_mm: {body: [98, 65, 200], cap_diameter: 35, cap_height: 50}
    estimates: body / cap split (box 98 x 65 x 200 + cap D35 H50), the reference's suggestion
    rgba: [0.92, 0.92, 0.88, 1.0]
  - name: pringles
    display_name: pringles
    ycb_id: 001_chips_can
    aliases: [YcbChipsCan]
    category: tall
    mass_g: 205
    listed_mm: [75, 250]
    shape: cylinder
    size_mm: {diameter: 75, height: 250}
    rgba: [0.8, 0.1, 0.1, 1.0]
  - name: wooden_block
    display_name: wooden block
    ycb_id: 036_wood_block
    aliases: [YcbWoodBlock]
    category: tall
    mass_g: 729
    listed_mm: [85, 85, 200]
    shape: box
    size_mm: [85, 85, 200]
    rgba: [0.8, 0.65, 0.45, 1.0]
  - name: cheezeit
    display_name: cheezeit
    ycb_id: 003_cracker_box
    aliases: [YcbCrackerBox]
    category: tall
    mass_g: 411
    listed_mm: [60, 158, 210]
    shape: box
    size_mm: [158, 60, 210]
    rgba: [0.85, 0.15, 0.1, 1.0]
  - name: master_chef
    display_name: master chef
    ycb_id: 002_master_chef_can
    aliases: [YcbMasterChefCan]
    category: tall
    mass_g: 414
    listed_mm: [102, 139]
    shape: cylinder
    size_mm: {diameter: 102, height: 139}
    rgba: [0.1, 0.3, 0.7, 1.0]
  - name: domino
    display_name: domino
    ycb_id: 004_sugar_box
    aliases: [YcbSugarBox]
    category: tall
    mass_g: 514
    listed_mm: [38, 89, 175]
    shape: box
    size_mm: [89, 38, 175]
    rgba: [0.95, 0.95, 0.95, 1.0]
  - name: mustard
    display_name: mustard
    ycb_id: 006_mustard_bottle
    aliases: [YcbMustardBottle]
    category: tall
    mass_g: 603
    listed_mm: [50, 85, 175]
    shape: oval_bottle
    size_mm: {body: [85, 50, 145], cap_diameter: 24, cap_height: 30}
    estimates: >-
      oval section as a stadium (85 x 50, round ends) 145 mm tall + cap D24 H30 (the reference
      suggests body ~145 and a small cap; cap diameter is an estimate)
    rgba: [0.95, 0.8, 0.1, 1.0]
  # ------------------------------------------------------------------ low profile (< 10 cm)
  - name: bowl
    display_name: bowl
    ycb_id: 024_bowl
    aliases: [YcbBowl]
    category: low_profile
    mass_g: 147
    listed_mm: [159, 53]
    shape: bowl
    size_mm:
      profile: [[35, 0], [62, 22], [79.5, 53]]
      height: 53
      wall: 3
      base: 3
    estimates: >-
      foot diameter 70 mm and the knee at (r 62, z 22) of the outer profile; wall and base 3 mm
      (the reference suggests ~3 mm)
    rgba: [0.8, 0.15, 0.1, 1.0]
  - name: red_cup
    display_name: red cup
    ycb_id: 065-g_cups
    aliases: []
    category: low_profile
    mass_g: 28
    listed_mm: [85, 72]
    shape: cup
    size_mm: {rim_diameter: 85, height: 72, bottom_ratio: 0.8, wall: 2, base: 2}
    estimates: >-
      no source maps cup colour to YCB letter (reference §2 caveat): red is taken as 065-g and
      yellow as 065-d, two distinct mid-size cups; bottom diameter 0.8 x rim (reference ESTIMATE);
      wall and base 2 mm
    rgba: [0.85, 0.1, 0.1, 1.0]
  - name: yellow_cup
    display_name: yellow cup
    ycb_id: 065-d_cups
    aliases: []
    category: low_profile
    mass_g: 19
    listed_mm: [70, 66]
    shape: cup
    size_mm: {rim_diameter: 70, height: 66, bottom_ratio: 0.8, wall: 2, base: 2}
    estimates: see red_cup (colour-to-letter mapping, bottom ratio, wall)
    rgba: [0.95, 0.85, 0.1, 1.0]
  - name: squishy_brick
    display_name: squishy brick
    ycb_id: 061_foam_brick
    aliases: [YcbFoamBrick]
    category: low_profile
    mass_g: 28
    listed_mm: [50, 75, 50]
    shape: box
    size_mm: [75, 50, 50]
    estimates: soft contact 3e3 N/m (reference 1e3-5e3 N/m), critically damped for its mass (the physics config's object_contact.overrides)
    rgba: [0.8, 0.3, 0.2, 1.0]
  - name: rubiks_cube
    display_name: rubik's cube
    ycb_id: 077_rubiks_cube
    aliases: [YcbRubiksCube]
    category: low_profile
    mass_g: 94
    listed_mm: [57, 57, 57]
    shape: box
    size_mm: [57, 57, 57]
    rgba: [0.2, 0.6, 0.25, 1.0]
  - name: tuna_can
    display_name: tuna can
    ycb_id: 007_tuna_fish_can
    aliases: [YcbTunaFishCan]
    category: low_profile
    mass_g: 171
    listed_mm: [85, 33]
    shape: cylinder
    size_mm: {diameter: 85, height: 33}
    rgba: [0.65, 0.65, 0.7, 1.0]
  - name: jello_red
    display_name: jello red
    ycb_id: 009_gelatin_box
    aliases: [YcbGelatinBox]
    category: low_profile
    mass_g: 97
    listed_mm: [28, 85, 73]
    shape: box
    size_mm: [85, 73, 28]
    estimates: rests lying flat (28 mm tall), as the grasp probe placed it
    rgba: [0.85, 0.2, 0.3, 1.0]
  - name: spam
    display_name: spam
    ycb_id: 010_potted_meat_can
    aliases: [YcbPottedMeatCan]
    category: low_profile
    mass_g: 370
    listed_mm: [50, 97, 82]
    shape: box
    size_mm: [97, 50, 82]
    estimates: square-cornered box (the real can has rounded corners)
    rgba: [0.2, 0.3, 0.6, 1.0]
  - name: jello_brown
    display_name: jello brown
    ycb_id: 008_pudding_box
    aliases: [YcbPuddingBox]
    category: low_profile
    mass_g: 187
    listed_mm: [35, 110, 89]
    shape: box
    size_mm: [110, 89, 35]
    estimates: rests lying flat (35 mm tall)
    rgba: [0.45, 0.3, 0.15, 1.0]
  - name: chain
    display_name: chain
    ycb_id: 059_chain
    aliases: [YcbChain]
    category: low_profile
    mass_g: 100
    listed_mm: [2, 4, 130]
    shape: chain
    size_mm: {links: 36, pitch: 36, link_radius: 4, end_gap: 1, inner_radius: 45, spacing: 16}
    estimates: >-
      the listing "2 x 4 x 130" is ambiguous (reference §2 caveat). Read in mm it is impossible
      (100 g in 1.04 cm^3 would be 96 g/cm^3); read in cm (2 x 4 cm links, 130 cm long) it fits
      100 g of ~2 mm steel wire. Built as 36 capsule links of 36 mm pitch (1.3 m), radius 4 mm
      (the flat-chain height between flat and on-edge links), laid flat in a spiral from r 45 mm
      with 16 mm between turns (about 18 cm across, 8 mm tall)
    rgba: [0.55, 0.55, 0.6, 1.0]
