//! Materials of synthetic objects: density (for the ground-truth mass), wall thickness for
//! hollow and thin-walled objects, and how they look. This is ground truth for generated data,
//! not the estimator's prior (that is `pipeline::mass`).

/// How a material is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Look {
    Matte,
    Glossy,
    Metal,
    /// Clear: the color camera sees it, LiDAR depth passes through it.
    Transparent,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    pub name: &'static str,
    pub density_kg_m3: f64,
    /// Wall thickness when the material makes a hollow or thin-walled object.
    pub wall_m: f64,
    /// Solid shapes (box, cylinder, sphere) of this material are thin-walled shells.
    pub shell: bool,
    pub rgb: [f64; 3],
    pub look: Look,
}

/// Densities are typical handbook values (Engineering ToolBox tables of wood, plastics,
/// metals and glass); the food entries are effective densities of packaged goods (mass of a
/// typical product over its outer volume).
pub const MATERIALS: &[Material] = &[
    Material {
        name: "pine",
        density_kg_m3: 500.0,
        wall_m: 0.004,
        shell: false,
        rgb: [0.80, 0.64, 0.42],
        look: Look::Matte,
    },
    Material {
        name: "oak",
        density_kg_m3: 700.0,
        wall_m: 0.004,
        shell: false,
        rgb: [0.62, 0.45, 0.27],
        look: Look::Matte,
    },
    Material {
        name: "beech",
        density_kg_m3: 720.0,
        wall_m: 0.004,
        shell: false,
        rgb: [0.78, 0.58, 0.40],
        look: Look::Glossy,
    },
    Material {
        name: "foam",
        density_kg_m3: 25.0,
        wall_m: 0.004,
        shell: false,
        rgb: [0.95, 0.95, 0.93],
        look: Look::Matte,
    },
    Material {
        name: "celluloid",
        density_kg_m3: 1350.0,
        wall_m: 0.0004,
        shell: true,
        rgb: [0.97, 0.55, 0.15],
        look: Look::Glossy,
    },
    Material {
        name: "pp",
        density_kg_m3: 905.0,
        wall_m: 0.0007,
        shell: true,
        rgb: [0.93, 0.96, 0.98],
        look: Look::Transparent,
    },
    Material {
        name: "pet",
        density_kg_m3: 1380.0,
        wall_m: 0.0003,
        shell: true,
        rgb: [0.90, 0.96, 0.98],
        look: Look::Transparent,
    },
    Material {
        name: "hdpe",
        density_kg_m3: 950.0,
        wall_m: 0.0008,
        shell: true,
        rgb: [0.94, 0.93, 0.88],
        look: Look::Glossy,
    },
    Material {
        name: "abs",
        density_kg_m3: 1040.0,
        wall_m: 0.002,
        shell: false,
        rgb: [0.85, 0.15, 0.12],
        look: Look::Glossy,
    },
    Material {
        name: "ceramic",
        density_kg_m3: 2300.0,
        wall_m: 0.005,
        shell: false,
        rgb: [0.93, 0.92, 0.88],
        look: Look::Glossy,
    },
    Material {
        name: "glass",
        density_kg_m3: 2500.0,
        wall_m: 0.003,
        shell: false,
        rgb: [0.92, 0.97, 0.96],
        look: Look::Transparent,
    },
    Material {
        name: "steel",
        density_kg_m3: 7850.0,
        wall_m: 0.001,
        shell: false,
        rgb: [0.62, 0.63, 0.66],
        look: Look::Metal,
    },
    Material {
        name: "aluminium",
        density_kg_m3: 2700.0,
        wall_m: 0.0002,
        shell: false,
        rgb: [0.78, 0.79, 0.81],
        look: Look::Metal,
    },
    Material {
        name: "rubber",
        density_kg_m3: 1100.0,
        wall_m: 0.003,
        shell: false,
        rgb: [0.20, 0.45, 0.80],
        look: Look::Matte,
    },
    Material {
        name: "fruit",
        density_kg_m3: 840.0,
        wall_m: 0.004,
        shell: false,
        rgb: [0.78, 0.12, 0.10],
        look: Look::Glossy,
    },
    Material {
        name: "canned_food",
        density_kg_m3: 1000.0,
        wall_m: 0.0003,
        shell: false,
        rgb: [0.75, 0.76, 0.78],
        look: Look::Metal,
    },
    Material {
        name: "packaged_food",
        density_kg_m3: 120.0,
        wall_m: 0.001,
        shell: false,
        rgb: [0.88, 0.62, 0.20],
        look: Look::Matte,
    },
    Material {
        name: "cardboard",
        density_kg_m3: 690.0,
        wall_m: 0.003,
        shell: true,
        rgb: [0.70, 0.55, 0.36],
        look: Look::Matte,
    },
];

pub fn material(name: &str) -> Option<&'static Material> {
    MATERIALS.iter().find(|m| m.name == name)
}

pub fn names() -> Vec<&'static str> {
    MATERIALS.iter().map(|m| m.name).collect()
}

/// Default material of a shape.
pub fn default_for(shape: super::shapes::ShapeKind) -> &'static str {
    use super::shapes::ShapeKind::*;
    match shape {
        Box => "pine",
        Cylinder => "oak",
        Sphere => "rubber",
        Mug => "ceramic",
        Bottle => "hdpe",
        Glass => "glass",
        Bowl => "ceramic",
    }
}
