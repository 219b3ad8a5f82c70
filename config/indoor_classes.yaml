# The detector's class filter: the 24 most common indoor COCO classes (the paper's indoor set).
# Labels as in config/coco80.txt. Edit to taste; an empty list keeps every class.
classes:
  - tv
  - couch
  - chair
  - umbrella
  - clock
  - bottle
  - potted plant
  - bed
  - dining table
  - laptop
  - keyboard
  - mouse
  - microwave
  - oven
  - refrigerator
  - sink
  - book
  - vase
  - teddy bear
  - cup
  - suitcase
  - backpack
  - handbag
  - toilet
