# Table of contents (Jupyter Book 1.x, jb-book format).
# The book follows the paper's order. Chapters are numbered continuously across
# the numbered parts, and equations are numbered per chapter: (2.3) is the
# third labelled equation of chapter 2. A single number such as (9) always
# means an equation of the paper.
format: jb-book
root: book/intro
parts:
  - caption: The problem
    numbered: true
    chapters:
      - file: book/problem

  - caption: The model and the controller
    numbered: true
    chapters:
      - file: notebooks/02_asap_energy
      - file: notebooks/03_servo_jacobian
      - file: notebooks/04_control_laws
      - file: notebooks/05_arap_approximation

  - caption: The paper's results
    numbered: true
    chapters:
      - file: notebooks/06_simulation_fig3        # Sect. V-A, Fig. 3
      - file: notebooks/07_table1_replayed        # Sect. V-B, Table I, Figs 5-10

  - caption: Explore
    numbered: true
    chapters:
      - file: notebooks/08_explore_sliders        # sliders; an animation in the book

  - caption: Beyond the paper
    numbered: true
    chapters:
      - file: notebooks/09_where_it_works         # when a constant Jacobian converges
      - file: notebooks/10_other_claims           # n, the rod's length, rings (Sect. V-B)
      - file: notebooks/11_grasp_selection        # where to grip (the paper's future work)
      - file: notebooks/12_benchmark              # seven Jacobians, three rods
      - file: notebooks/13_other_simulator        # Yu et al.'s Obi rods, another simulator

  - caption: Back matter
    numbered: false
    chapters:
      - file: book/bibliography
      - file: book/api
        sections:
          - file: book/api/top
          - file: book/api/control
          - file: book/api/plants
          - file: book/api/loop
          - file: book/api/analysis
          - file: book/api/space
          - file: book/api/plots
          - file: book/api/bookcode
          - file: book/api/benchmark
          - file: book/api/experiments
