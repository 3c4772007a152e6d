$schema: "https://json-schema.org/draft/2020-12/schema"
title: dualstage configuration
description: >
  Parameters of the dual-stage machine, the extended command governor and the
  workflow, in SI units. Semantic checks that a schema cannot express
  (eps < delta, lower < upper limits, ...) are made by dualstage.config.
type: object
additionalProperties: false
required: [timing, limits, stroke, plant, governor, sets, tolerances, simulation, robust, study, patterns, controllers, select, extensions, default_pattern, default_controller, reference]
$defs:
  positive: {type: number, exclusiveMinimum: 0}
  interval:
    type: array
    items: {type: number}
    minItems: 2
    maxItems: 2
  numbers: {type: array, minItems: 1, items: {type: number}}
  matrix: {type: array, minItems: 1, items: {anyOf: [{type: number}, {$ref: "#/$defs/numbers"}]}}
  roots:
    type: array
    description: "real roots as numbers, a complex pair as [re, im] with im > 0 [rad/s]"
    items: {anyOf: [{type: number}, {type: array, items: {type: number}, minItems: 2, maxItems: 2}]}
  slow_model:
    type: object
    description: >
      A stable SISO closed loop from position command to position (eq. 8). The keys of the
      model form (second_order: natural_frequency_hz, damping; transfer_function: num, den;
      zeros_poles_gain: zeros, poles, gain; state_space: A, B, C, D) are checked by
      dualstage.realization, with the stability, DC gain and relative degree.
    additionalProperties: false
    properties:
      model: {enum: [second_order, transfer_function, zeros_poles_gain, state_space]}
      normalize: {type: boolean, description: "scale the DC gain to 1 instead of refusing a model whose gain is not 1"}
      natural_frequency_hz: {$ref: "#/$defs/positive"}
      damping: {$ref: "#/$defs/positive"}
      num: {$ref: "#/$defs/numbers", description: "numerator coefficients, descending powers of s"}
      den: {$ref: "#/$defs/numbers", description: "denominator coefficients, descending powers of s"}
      zeros: {type: array, items: {$ref: "#/$defs/roots/items"}}
      poles: {$ref: "#/$defs/roots", minItems: 1}
      gain: {type: number}
      A: {$ref: "#/$defs/matrix"}
      B: {$ref: "#/$defs/matrix"}
      C: {$ref: "#/$defs/matrix"}
      D: {anyOf: [{type: number}, {$ref: "#/$defs/matrix"}]}
properties:
  timing:
    type: object
    additionalProperties: false
    required: [Ts, M, N]
    properties:
      Ts: {$ref: "#/$defs/positive", description: "slow-stage sampling period [s]"}
      M: {type: integer, minimum: 1, description: "T_s / T_f"}
      N: {type: integer, minimum: 1, description: "T_s / T_p"}
  limits:
    type: object
    additionalProperties: false
    required: [position, velocity, acceleration]
    properties:
      position: {$ref: "#/$defs/interval"}
      velocity: {$ref: "#/$defs/interval"}
      acceleration: {$ref: "#/$defs/interval"}
  stroke:
    type: object
    additionalProperties: false
    required: [delta, eps]
    properties:
      delta: {$ref: "#/$defs/positive"}
      eps: {$ref: "#/$defs/positive"}
  plant:
    type: object
    additionalProperties: false
    required: [slow, fast]
    properties:
      slow: {$ref: "#/$defs/slow_model", description: "slow stage of the x axis (and of y, without slow_y)"}
      slow_y: {$ref: "#/$defs/slow_model", description: "slow stage of the y axis, if it differs"}
      fast:
        type: object
        additionalProperties: false
        required: [time_constant_s]
        properties:
          time_constant_s: {$ref: "#/$defs/positive"}
  governor:
    type: object
    additionalProperties: false
    required: [nbar, Q, R]
    properties:
      nbar: {type: integer, minimum: 1}
      Q: {$ref: "#/$defs/positive"}
      R: {$ref: "#/$defs/positive"}
  sets:
    type: object
    additionalProperties: false
    required: [steady_state_margin, intersample, intersample_points, max_steps]
    properties:
      steady_state_margin: {$ref: "#/$defs/positive"}
      intersample: {enum: [hull, tightened, paper]}
      intersample_points: {type: integer, minimum: 1, maximum: 16, description: "constrained points per T_p interval (hull: >= 2; tightened)"}
      max_steps: {type: integer, minimum: 1}
  tolerances:
    type: object
    additionalProperties: false
    required: [solver, verify, accept, stroke_box_margin]
    properties:
      solver: {$ref: "#/$defs/positive"}
      verify: {$ref: "#/$defs/positive"}
      accept: {$ref: "#/$defs/positive"}
      stroke_box_margin: {$ref: "#/$defs/positive"}
  simulation:
    type: object
    additionalProperties: false
    required: [time_limit_s, initial_state, machining, mismatch, noise]
    properties:
      time_limit_s: {$ref: "#/$defs/positive"}
      initial_state: {enum: [rest_at_first_reference]}
      machining: {enum: [greedy, planned], description: "which points each T_s interval machines (dualstage.simulate)"}
      mismatch:
        type: object
        additionalProperties: false
        required: [natural_frequency, damping]
        properties:
          natural_frequency: {type: number, exclusiveMinimum: -1, maximum: 1}
          damping: {type: number, exclusiveMinimum: -1, maximum: 1}
      noise:
        type: object
        additionalProperties: false
        required: [position, velocity, seed]
        properties:
          position: {type: number, minimum: 0}
          velocity: {type: number, minimum: 0}
          seed: {type: integer, minimum: 0}
  robust:
    type: object
    additionalProperties: false
    required: [natural_frequency, damping, noise_position, noise_velocity]
    properties:
      natural_frequency: {type: number, minimum: 0, exclusiveMaximum: 1}
      damping: {type: number, minimum: 0, exclusiveMaximum: 1}
      noise_position: {type: number, minimum: 0}
      noise_velocity: {type: number, minimum: 0}
  study:
    type: object
    additionalProperties: false
    required: [pattern, controller, natural_frequency, damping, noise_position, robust_bound]
    properties:
      pattern: {type: string}
      controller: {type: string}
      natural_frequency: {type: array, minItems: 1, items: {type: number, exclusiveMinimum: -1, maximum: 1}}
      damping: {type: array, minItems: 1, items: {type: number, exclusiveMinimum: -1, maximum: 1}}
      noise_position: {type: array, minItems: 1, items: {type: number, minimum: 0}}
      robust_bound:
        type: object
        additionalProperties: false
        required: [natural_frequency, damping, noise_position]
        properties:
          natural_frequency: {type: number, minimum: 0, exclusiveMaximum: 1}
          damping: {type: number, minimum: 0, exclusiveMaximum: 1}
          noise_position: {type: number, minimum: 0}
          noise_velocity: {type: number, minimum: 0}
  patterns:
    type: object
    minProperties: 1
    propertyNames: {pattern: "^[A-Za-z0-9_-]+$"}
    additionalProperties:
      type: object
      required: [family]
      properties:
        family: {enum: [paper_like, pcb, spiral, raster, csv, excellon]}
        seed: {type: integer, minimum: 0}
        n_points: {type: integer, minimum: 1}
        margin: {type: number, minimum: 0}
        path: {type: string}
  controllers:
    type: object
    minProperties: 1
    propertyNames: {pattern: "^[A-Za-z0-9_-]+$"}
    additionalProperties:
      type: object
      required: [kind]
      properties:
        kind: {type: string}
  select:
    type: object
    additionalProperties: false
    required: [patterns, controllers]
    properties:
      patterns: {oneOf: [{const: all}, {type: array, minItems: 1, items: {type: string}}]}
      controllers: {oneOf: [{const: all}, {type: array, minItems: 1, items: {type: string}}]}
  extensions:
    type: object
    additionalProperties: false
    required: [controller_modules, rules, runs]
    properties:
      controller_modules: {type: array, items: {type: string}}
      rules: {type: array, items: {type: string}}
      runs:
        type: array
        uniqueItems: true
        items: {type: string, pattern: "^[A-Za-z0-9_-]+$"}
  default_pattern: {type: string}
  default_controller: {type: string}
  reference:
    type: object
    additionalProperties: false
    required: [methods]
    properties:
      methods:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [taut, lp]}
  sweeps:
    type: object
    description: "named parameter sweeps (dualstage.sweeps): results/sweeps/NAME/table.csv"
    propertyNames: {pattern: "^[A-Za-z0-9_-]+$"}
    additionalProperties:
      type: object
      additionalProperties: false
      required: [patterns, controllers]
      properties:
        patterns: {oneOf: [{const: all}, {type: array, minItems: 1, uniqueItems: true, items: {type: string}}]}
        controllers: {oneOf: [{const: all}, {type: array, minItems: 1, uniqueItems: true, items: {type: string}}]}
        grid:
          type: object
          description: "dotted config key -> the values it takes; the points are their Cartesian product"
          minProperties: 1
          additionalProperties: {type: array, minItems: 1, uniqueItems: true}
        samples:
          type: object
          additionalProperties: false
          required: [n, seed, ranges]
          properties:
            n: {type: integer, minimum: 1}
            seed: {type: integer, minimum: 0}
            method: {enum: [lhs, uniform], description: "Latin hypercube (scipy.stats.qmc) or independent uniform draws"}
            ranges:
              type: object
              description: "dotted config key -> [lower, upper]"
              minProperties: 1
              additionalProperties: {$ref: "#/$defs/interval"}
