format: jb-book
root: book/intro
parts:
  - caption: The method
    chapters:
      - file: book/method
      - file: book/experts
      - file: book/validation
  - caption: Preference-level analysis
    chapters:
      - file: book/halfcheetah
        sections:
          - file: book/cells/halfcheetah_0.25-0.75
            title: "HalfCheetah, ω = (0.25, 0.75)"
          - file: book/cells/halfcheetah_0.5-0.5
            title: "HalfCheetah, ω = (0.5, 0.5)"
          - file: book/cells/halfcheetah_0.75-0.25
            title: "HalfCheetah, ω = (0.75, 0.25)"
      - file: book/ant
        sections:
          - file: book/cells/ant_0.25-0.75
            title: "Ant, ω = (0.25, 0.75)"
          - file: book/cells/ant_0.5-0.5
            title: "Ant, ω = (0.5, 0.5)"
          - file: book/cells/ant_0.75-0.25
            title: "Ant, ω = (0.75, 0.25)"
      - file: book/swimmer
        sections:
          - file: book/cells/swimmer_0.25-0.75
            title: "Swimmer, ω = (0.25, 0.75)"
          - file: book/cells/swimmer_0.5-0.5
            title: "Swimmer, ω = (0.5, 0.5)"
          - file: book/cells/swimmer_0.75-0.25
            title: "Swimmer, ω = (0.75, 0.25)"
  - caption: Results
    chapters:
      - file: book/tables
      - file: book/clusters
      - file: book/paper_audit
      - file: book/claims
      - file: book/stability
  - caption: Beyond the paper
    chapters:
      - file: book/three_objectives
        sections:
          - file: book/cells/mo-hopper-v5_0.333333-0.333333-0.333333
            title: "Hopper, ω = (1/3, 1/3, 1/3)"
          - file: book/cells/mo-hopper-v5_0.6-0.2-0.2
            title: "Hopper, ω = (0.6, 0.2, 0.2)"
          - file: book/cells/mo-hopper-v5_0.2-0.2-0.6
            title: "Hopper, ω = (0.2, 0.2, 0.6)"
      - file: book/own_policy
  - caption: About this book
    chapters:
      - file: book/glossary
      - file: book/reproduce
      - file: book/provenance
