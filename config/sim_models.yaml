# Furniture models of the simulated world, from Debian's sweethome3d-furniture package.
# key: {library: .sh3f file stem, id: catalogue id, label/class_id: the COCO class (0-based),
#       licence, scale: extra uniform scale}. Recall of YOLOX-Nano on each: ../shared/SIM_ASSETS.md.
models:
  chair2:        {library: BlendSwap-CC-0,  id: chair2,             label: chair,        class_id: 56, licence: CC0}
  chair:         {library: BlendSwap-CC-0,  id: chair,              label: chair,        class_id: 56, licence: CC0}
  oak_chair:     {library: BlendSwap-CC-0,  id: oakChair,           label: chair,        class_id: 56, licence: CC0}
  plastic_chair: {library: BlendSwap-CC-0,  id: plasticChair,       label: chair,        class_id: 56, licence: CC0}
  chair4:        {library: BlendSwap-CC-BY, id: chair4,             label: chair,        class_id: 56, licence: CC-BY-3.0}
  plant:         {library: BlendSwap-CC-0,  id: plant,              label: potted plant, class_id: 58, licence: CC0}
  little_plant:  {library: BlendSwap-CC-0,  id: littlePlant,        label: potted plant, class_id: 58, licence: CC0}
  spider_plant:  {library: BlendSwap-CC-BY, id: spider_plant,       label: potted plant, class_id: 58, licence: CC-BY-3.0}
  tv:            {library: Scopia,          id: tv,                 label: tv,           class_id: 62, licence: CC-BY-3.0}
  wall_flat_tv:  {library: Scopia,          id: wall-flat-tv,       label: tv,           class_id: 62, licence: CC-BY-3.0}
  wine_bottle:   {library: Scopia,          id: wine_bottle,        label: bottle,       class_id: 39, licence: CC-BY-3.0}
  red_wine:      {library: KatorLegaz,      id: red-wine-bottle-01, label: bottle,       class_id: 39, licence: CC-BY-3.0}
  teddy_bear:    {library: BlendSwap-CC-0,  id: teddyBear,          label: teddy bear,   class_id: 77, licence: CC0, scale: 1.7}
  burlap_sofa:   {library: Scopia,          id: burlap_sofa,        label: couch,        class_id: 57, licence: CC-BY-3.0}
  sofa2:         {library: BlendSwap-CC-0,  id: sofa2,              label: couch,        class_id: 57, licence: CC0}
  laptop:        {library: KatorLegaz,      id: apple-ibook-2001,   label: laptop,       class_id: 63, licence: CC-BY-3.0}
  alarm_clock:   {library: BlendSwap-CC-BY, id: clock,              label: clock,        class_id: 74, licence: CC-BY-3.0, scale: 4.0}
  # people walking through a repeat run (scenario changes.people): detected as person, kept out of the map
  mannequin_male:   {library: Scopia, id: mannequinMale,      label: person, class_id: 0, licence: CC-BY-3.0}
  mannequin_female: {library: Scopia, id: mannequinBrunette,  label: person, class_id: 0, licence: CC-BY-3.0}
