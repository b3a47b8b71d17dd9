//! The data tables of the geometry backend: density priors with their fill factors, wall
//! materials, containers and contents, each value with its source (see the stage's module
//! documentation).

/// A density prior.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prior {
    /// Label words that select this prior ("box of crackers", "mug").
    pub keys: &'static [&'static str],
    pub material: &'static str,
    /// Density of the material itself, kg/m³.
    pub density_kg_m3: f64,
    /// Share of the enclosed volume that is material.
    pub fill: f64,
    /// Multiplicative uncertainty of density × fill (the interval is [m/f, m·f]).
    pub spread: f64,
}

impl Prior {
    pub fn effective_density(&self) -> f64 {
        self.density_kg_m3 * self.fill
    }
}

macro_rules! p {
    ($keys:expr, $mat:expr, $rho:expr, $fill:expr, $spread:expr) => {
        Prior {
            keys: $keys,
            material: $mat,
            density_kg_m3: $rho,
            fill: $fill,
            spread: $spread,
        }
    };
}

/// The priors. Ceramic 2300 (stoneware 2200–2400), soda-lime glass 2500, PET 1380, HDPE 950,
/// PP 905, ABS 1040, aluminium 2700, steel 7850, cast iron 7200, paperboard 700, paraffin 900,
/// natural rubber 1100, granite 2650, clay brick 1900, polyurethane sponge 30: Engineering
/// ToolBox. Wood: USDA Wood Handbook (softwoods 350–550, hardwoods 550–800).
#[rustfmt::skip]
pub const PRIORS: &[Prior] = &[
    // 350 g mug, D 8.5 cm H 9.5 cm plus handle ≈ 0.54 L: 650 kg/m³ → 0.28 of ceramic.
    p!(&["mug", "coffee mug", "ceramic mug"], "ceramic", 2300.0, 0.28, 1.35),
    // 200 g teacup, ≈ 0.35 L envelope: 570 kg/m³.
    p!(&["cup", "teacup", "coffee cup", "tea cup"], "ceramic", 2300.0, 0.25, 1.5),
    // 120 g espresso cup, D 6 cm H 6 cm plus handle ≈ 0.18 L: 670 kg/m³.
    p!(&["espresso cup"], "ceramic", 2300.0, 0.29, 1.4),
    // 225 g tumbler, D 7 cm H 10 cm ≈ 0.38 L: 590 kg/m³.
    p!(&["drinking glass", "glass", "tumbler", "water glass"], "soda-lime glass", 2500.0, 0.235, 1.4),
    // 150 g wine glass, bounding envelope ≈ 0.5 L: 300 kg/m³.
    p!(&["wine glass"], "soda-lime glass", 2500.0, 0.12, 1.6),
    // 12 g disposable cup, D 7.5 cm H 9.5 cm ≈ 0.4 L: 30 kg/m³.
    p!(&["plastic cup", "disposable cup"], "polypropylene", 905.0, 0.033, 1.7),
    // 10 g paper cup, ≈ 0.35 L: 29 kg/m³.
    p!(&["paper cup"], "paperboard", 700.0, 0.041, 1.7),
    // 30 g empty bottle, D 6 cm H 19 cm ≈ 0.5 L: 60 kg/m³.
    p!(&["plastic bottle", "shampoo bottle", "empty bottle", "pet bottle"], "HDPE/PET", 950.0, 0.063, 2.0),
    // 520 g full 500 ml water bottle, ≈ 0.6 L envelope: 870 kg/m³.
    p!(&["water bottle", "bottle of water", "full bottle"], "water", 1000.0, 0.87, 1.3),
    // 200 g empty 330 ml beer bottle, D 6 cm H 23 cm ≈ 0.5 L: 400 kg/m³.
    p!(&["glass bottle", "beer bottle", "wine bottle"], "soda-lime glass", 2500.0, 0.16, 1.6),
    // A bottle of unknown material and contents.
    p!(&["bottle"], "plastic or glass, empty or full", 1000.0, 0.2, 3.0),
    // A tub, a canister or a container of unknown material and contents, as a bottle.
    p!(&["container", "tub", "canister"], "plastic, empty or full", 1000.0, 0.2, 3.0),
    // A food storage container named by its material or use holds nothing the label names,
    // as a "plastic bottle" is an empty one: a 1.2 L polypropylene box with its lid, about
    // 17 x 12 x 8 cm (1.6 L) and 0.12 kg: 75 kg/m³, 0.083 of PP.
    p!(&["plastic container", "food container", "storage container", "food storage container", "tupperware", "plastic box", "plastic tub", "lunch box", "lunchbox"], "polypropylene, empty", 905.0, 0.083, 1.6),
    // A vacuum flask: a 0.5 L stainless double-walled bottle weighs about 0.35 kg in D 7 cm
    // H 25 cm (0.96 L): 365 kg/m³, 0.046 of steel; a drink inside adds up to 0.5 kg.
    p!(&["thermos", "vacuum flask", "insulated bottle", "thermos flask"], "stainless steel double wall", 7850.0, 0.046, 1.8),
    // 345 g full 330 ml can, D 6.6 cm H 11.5 cm ≈ 0.39 L: 880 kg/m³.
    p!(&["soda can", "can of soda", "beer can", "drink can"], "beverage", 1000.0, 0.88, 1.2),
    // 400 g can of soup, D 7.5 cm H 10.5 cm ≈ 0.46 L: 870 kg/m³.
    p!(&["can of soup", "soup can", "canned food", "tin can", "can", "tin"], "food in a steel can", 1000.0, 0.87, 1.3),
    // 240 g of cashews in a D 10 cm H 12 cm canister ≈ 0.94 L (filled to 80%): 260 kg/m³.
    p!(&["cashew can", "can of nuts", "nut can", "can of cashews"], "nuts", 520.0, 0.5, 1.5),
    // 75-count wipes canister, 650 g, D 10 cm H 18 cm ≈ 1.4 L: 460 kg/m³.
    p!(&["wipes", "wipes canister", "disinfecting wipes"], "wet wipes", 1000.0, 0.46, 1.5),
    // 300 g shoebox, 33 x 19 x 11 cm ≈ 6.9 L: 43 kg/m³.
    p!(&["box", "cardboard box", "carton", "shoebox"], "cardboard", 690.0, 0.065, 2.0),
    // 250 g box of crackers, 16 x 6 x 21 cm ≈ 2 L: 125 kg/m³; 375 g cereal box 3.6 L: 105.
    p!(&["box of crackers", "cracker box", "cereal box", "box of cereal", "crackers", "cereal"], "packaged dry food", 600.0, 0.19, 1.5),
    // 400 g paperback, 18 x 11 x 3 cm ≈ 0.6 L: 670 kg/m³.
    p!(&["book", "notebook", "paperback"], "paper", 900.0, 0.75, 1.3),
    // A 100-page magazine of coated paper, 0.25 kg in 27.5 x 21 x 0.6 cm (0.35 L).
    p!(&["magazine", "catalog", "catalogue", "comic", "comic book"], "coated paper", 720.0, 1.0, 1.3),
    // Apples float: 0.8–0.9 g/cm³.
    p!(&["apple"], "apple flesh", 840.0, 1.0, 1.2),
    p!(&["orange", "lemon", "lime", "grapefruit"], "citrus", 950.0, 1.0, 1.2),
    p!(&["banana"], "banana", 950.0, 1.0, 1.3),
    // Fleshy fruit without the apple's air spaces: 78–90% water with 8–15% sugars (USDA
    // National Nutrient Database, raw peaches, pears, plums, cherries, strawberries, grapes),
    // i.e. juice of 1.03–1.06 g/cm³ (sucrose solution tables) in cells with a few per cent
    // of intercellular air: about as dense as water.
    p!(&["peach", "nectarine", "apricot", "plum", "pear", "cherry", "strawberry", "grape", "kiwi", "mango"], "fruit flesh", 1000.0, 1.0, 1.2),
    // Avocado: 73% water with 15% fat (0.92 g/cm³) around a seed (USDA): about water.
    p!(&["avocado"], "fruit flesh and seed", 1000.0, 1.0, 1.2),
    // Carrots and parsnips sink (about 1.04 g/cm³); cucumbers and courgettes, 95% water with
    // a little air, float (about 0.96) (FAO/INFOODS Density Database v2).
    p!(&["carrot", "parsnip"], "root vegetable", 1040.0, 1.0, 1.15),
    p!(&["cucumber", "zucchini", "courgette"], "vegetable", 960.0, 1.0, 1.15),
    // Potatoes sink: about 1.08 g/cm³.
    p!(&["potato"], "potato", 1080.0, 1.0, 1.15),
    p!(&["egg"], "egg", 1030.0, 1.0, 1.1),
    p!(&["tomato", "onion"], "vegetable", 970.0, 1.0, 1.2),
    // Bread: 0.2–0.3 g/cm³. A sandwich (200 g in 12 x 12 x 5 cm) or a ring doughnut (60 g
    // in D 9 cm x 3.5 cm, its hole included) is about as dense; a baguette's crust holds
    // more air (250 g in 65 x 6 x 5 cm, 130 kg/m³), a croissant's layers more still (45 g in
    // 12 x 7 x 5 cm, 110).
    p!(&["bread", "loaf", "sandwich", "donut", "doughnut", "bun"], "bread", 250.0, 1.0, 1.4),
    p!(&["baguette", "croissant", "pastry"], "bread with an open crumb", 120.0, 1.0, 1.4),
    // Heads of leaves hold air among them: a 0.9 kg white cabbage is tightly packed in D 13 cm
    // (1.15 L sphere, 780 kg/m³), a 0.6 kg iceberg lettuce looser in D 15 cm (1.8 L, 340), a
    // 0.5 kg head of broccoli looser again, florets on stalks in about 15 x 15 x 12 cm
    // (2.7 L, 185).
    p!(&["cabbage", "red cabbage"], "packed leaves", 780.0, 1.0, 1.2),
    p!(&["lettuce", "iceberg lettuce"], "leaves", 340.0, 1.0, 1.4),
    p!(&["broccoli", "cauliflower"], "florets on stalks", 185.0, 1.0, 1.5),
    // Melons are about 92% water (USDA) and float a little: about 960 kg/m³; a pineapple's
    // flesh the same, its crown a fifth of its length and little of its mass (1.0 kg fruit in
    // D 11 x 30 cm with the crown, 2.9 L: 350 kg/m³ of the envelope); a coconut, a hard shell
    // around water and meat, 0.7 kg in D 12 cm (0.9 L sphere): 770.
    p!(&["watermelon", "melon", "cantaloupe"], "fruit flesh", 960.0, 1.0, 1.15),
    p!(&["pineapple"], "fruit flesh and its crown", 960.0, 0.37, 1.4),
    p!(&["coconut"], "shell, meat and water", 770.0, 1.0, 1.25),
    // ITTF: 2.7 g, 40 mm (33.5 cm³): 81 kg/m³.
    p!(&["ping pong ball", "table tennis ball"], "celluloid shell", 1350.0, 0.06, 1.15),
    // ITF: 57 g, 6.7 cm (157 cm³): 363 kg/m³.
    p!(&["tennis ball"], "rubber shell and felt", 1100.0, 0.33, 1.15),
    // USGA: 45.9 g, 42.7 mm (40.7 cm³): 1130 kg/m³.
    p!(&["golf ball"], "ionomer and rubber", 1130.0, 1.0, 1.1),
    // Solid bouncy balls; many rubber balls are hollow, hence the spread.
    p!(&["rubber ball", "bouncy ball"], "natural rubber", 1100.0, 1.0, 1.6),
    // A ball of unknown kind (mostly hollow toy balls).
    p!(&["ball"], "hollow ball", 1100.0, 0.15, 3.0),
    p!(&["steel ball", "ball bearing", "metal ball"], "steel", 7850.0, 1.0, 1.05),
    // IRF/USA Racquetball: 57 mm (97 cm³), about 40 g: 412 kg/m³, a hollow rubber shell.
    p!(&["racquetball", "racquet ball"], "rubber shell", 1100.0, 0.375, 1.15),
    // A glass marble is solid soda-lime glass; marble the stone is 2560–2750.
    p!(&["marble", "glass marble"], "glass or stone", 2550.0, 1.0, 1.1),
    // Dice: solid cellulose acetate, PMMA or ABS, 1040–1300.
    p!(&["dice", "die"], "cellulose acetate or acrylic", 1200.0, 1.0, 1.12),
    // A padlock's body is solid steel or brass (7850–8500) around a keyway and a pin
    // cylinder; the shackle, a loop of rod, fills little of the box above the body (about a
    // third of its height): about two thirds of the envelope is metal.
    p!(&["padlock", "lock"], "steel or brass", 8000.0, 0.65, 1.35),
    // A chain heaped on the table: steel links, most of the heap's envelope air.
    p!(&["chain", "steel chain", "metal chain"], "steel", 7850.0, 0.3, 1.6),
    p!(&["weight", "dumbbell", "steel weight", "kettlebell"], "cast iron or steel", 7500.0, 1.0, 1.1),
    p!(&["foam", "sponge", "foam cube", "foam block"], "polymer foam", 30.0, 1.0, 1.8),
    // Foods by their composition: a food's density is 1 / Σ xᵢ/ρᵢ over its mass fractions of
    // water, protein, fat, carbohydrate and ash (USDA nutrient data), with the densities of
    // those components at 20 °C (Choi and Okos, 1986): 998, 1320, 917, 1593 and 2420 kg/m³.
    // Cheddar (37% water, 25 protein, 33 fat, 1.3 carbohydrate, 3.9 ash): 1060.
    p!(&["cheese", "cheddar", "block of cheese", "wedge of cheese"], "cheese", 1060.0, 1.0, 1.1),
    // Cream cheese (53, 6, 34, 5, 1): 1015.
    p!(&["cream cheese"], "cream cheese", 1015.0, 1.0, 1.1),
    // Milk chocolate (1.5, 7.6, 29.7, 59.4, 1.5): 1290, a solid bar.
    p!(&["chocolate", "chocolate bar", "bar of chocolate", "candy bar"], "chocolate", 1290.0, 1.0, 1.1),
    // Ice cream is a mix of about 1100 kg/m³ frozen with 60–120% of its volume in air, its
    // overrun (Goff and Hartel, Ice Cream, 7th ed., 2013): 500–690 kg/m³.
    p!(&["ice cream", "tub of ice cream", "pint of ice cream"], "ice cream", 590.0, 1.0, 1.2),
    // Butter: 0.91 g/cm³ (FAO/INFOODS Density Database 2.0), a block in its wrapper.
    p!(&["butter", "stick of butter", "block of butter"], "butter", 911.0, 1.0, 1.1),
    // Crayons and candles are paraffin (900); a box or a handful of crayons is about 60%
    // wax, the rest the gaps between the sticks.
    p!(&["crayon"], "paraffin", 900.0, 0.6, 1.4),
    // Rope coiled: nylon 1140, cotton 1540 (fibre densities, Engineering ToolBox); a coil of
    // laid rope is about half fibre.
    p!(&["rope", "coil of rope", "cord"], "nylon or cotton fibre", 1300.0, 0.45, 1.5),
    // Folded clothes and towels: cotton fibre 1540 (polyester 1380), a folded garment about
    // 15% fibre and 85% air between the yarns and the folds.
    p!(&["t shirt", "shirt", "towel", "sock", "clothes", "cloth", "sweater"], "cotton fabric", 1540.0, 0.15, 1.7),
    p!(&["wood", "wooden", "wooden block", "wooden cube", "wooden cylinder", "pine", "oak", "block of wood"], "wood", 600.0, 1.0, 1.35),
    // LEGO 2x4 brick: 2.3 g, 31.8 x 15.8 x 11.4 mm (5.7 cm³): 400 kg/m³.
    p!(&["lego", "lego brick"], "ABS", 1040.0, 0.39, 1.3),
    // DUPLO 2x4 brick: 6.6 g, 64 x 32 x 24 mm (49 cm³): 135 kg/m³.
    // Mega Bloks and other toddlers' building bricks are moulded like DUPLO's.
    p!(&["duplo", "duplo brick", "toy block", "plastic block", "lego duplo", "toy brick", "building brick", "building block", "mega bloks", "mega blok"], "ABS", 1040.0, 0.13, 1.5),
    p!(&["stone", "rock", "pebble"], "granite", 2650.0, 1.0, 1.15),
    p!(&["brick"], "fired clay", 1900.0, 1.0, 1.2),
    p!(&["candle"], "paraffin", 900.0, 1.0, 1.15),
    p!(&["soap", "bar of soap", "soap bar"], "soap", 1100.0, 1.0, 1.15),
    // 195 g phone, 14.7 x 7.1 x 0.8 cm (83 cm³): 2350 kg/m³.
    p!(&["phone", "smartphone", "cell phone", "mobile phone"], "electronics", 2350.0, 1.0, 1.2),
    // 100 g remote, ≈ 180 cm³: 550 kg/m³.
    p!(&["remote", "remote control"], "electronics and plastic", 550.0, 1.0, 1.4),
    // 90 g mouse, ≈ 200 cm³: 450 kg/m³.
    p!(&["mouse", "computer mouse"], "electronics and plastic", 450.0, 1.0, 1.4),
    // 250 g stapler, ≈ 300 cm³: 830 kg/m³.
    p!(&["stapler"], "steel and plastic", 830.0, 1.0, 1.4),
    // 80 g scissors, bounding 21 x 8 x 1 cm (168 cm³): 475 kg/m³.
    p!(&["scissors"], "steel and plastic", 7850.0, 0.06, 2.0),
    // Pens and markers are hollow: a polypropylene barrel (905 kg/m³) a millimetre or so
    // thick, about a third of a 19 mm marker's cross-section, around an ink refill or a
    // fibre reservoir that holds ink in under half the bore; pencils are cedar (380–500)
    // around a graphite core. About 0.6 of the barrel's density fills the envelope.
    p!(&["pen", "marker", "pencil"], "plastic barrel around an ink reservoir", 905.0, 0.6, 1.5),
    // 100 g roll of tape, D 10 cm H 2.5 cm with its hole filled (196 cm³): 510 kg/m³.
    p!(&["tape", "roll of tape", "tape roll"], "plastic film on cardboard", 1000.0, 0.51, 1.5),
    p!(&["plush", "stuffed animal", "teddy bear", "plush toy"], "fabric and fibre fill", 60.0, 1.0, 1.8),
    // A bag named alone (a carrier bag, a handbag) holds an unknown load: empty, a plastic
    // carrier bag weighs 5-30 g, a paper one 50 g; a full grocery bag 5-8 kg in its 20-25 L
    // (up to 350 kg/m³), one holding a few light things about 30. 100 kg/m³, the geometric
    // middle of those two, with the spread of the backpack's load. (A bag whose contents the
    // label names is weighed as that bag of them.)
    p!(&["bag", "plastic bag", "paper bag", "shopping bag", "grocery bag", "carrier bag", "tote bag", "tote", "handbag", "purse", "garbage bag", "trash bag", "bin bag"], "a bag, its load unknown", 100.0, 1.0, 3.0),
    // A backpack's load is unknown: an empty 25 L daypack weighs 0.4–0.8 kg, one packed for
    // school 4–7 kg, in a 30–40 L envelope: 15–230 kg/m³, about 60 with a wide spread.
    p!(&["backpack", "rucksack", "daypack", "knapsack", "school bag", "schoolbag"], "fabric pack, its load unknown", 1000.0, 0.06, 3.0),
    // Pillows and cushions are polyester fibre fill (1380 kg/m³) in a cover: a 0.6 kg bed
    // pillow in 50 x 70 x 15 cm (52 L), a 0.4 kg sofa cushion in 45 x 45 x 12 cm (24 L):
    // 12–17 kg/m³. A folded 1.5 kg fleece blanket, 40 x 30 x 15 cm (18 L): 83.
    p!(&["pillow", "cushion"], "polyester fibre fill", 15.0, 1.0, 1.8),
    p!(&["blanket", "duvet", "quilt"], "folded fabric", 85.0, 1.0, 1.8),
    // Hats and caps are fabric shells around air: a 80 g baseball cap in 25 x 18 x 12 cm
    // (5.4 L), a 100 g felt hat in 30 x 25 x 12 cm (9 L): 11–15 kg/m³.
    p!(&["hat", "baseball cap", "beanie", "sun hat"], "fabric shell", 14.0, 1.0, 1.8),
    // A 50 g knitted glove lying flat, 25 x 11 x 2 cm (0.55 L).
    p!(&["glove", "mitten"], "knitted fabric", 90.0, 1.0, 1.6),
    // Sunglasses folded, 30 g in 14 x 5 x 4 cm (0.28 L).
    p!(&["sunglasses", "eyeglasses", "spectacles"], "plastic frame and lenses", 107.0, 1.0, 1.6),
    // A 24" monitor on its stand, 3.5 kg in 54 x 20 x 42 cm (45 L).
    p!(&["monitor", "computer monitor"], "panel, electronics and stand", 78.0, 1.0, 1.6),
    // Keys are brass or nickel silver (8400-8700 kg/m³) cut thin: a 6 g house key fills a
    // fifth of its 5.5 x 2.2 x 0.25 cm box (3 cm³, 2000 kg/m³); a 50 g bunch on a ring lies
    // in 8 x 5 x 2 cm (80 cm³, 625). "keys" reads as "key", so one prior spans both: 1100.
    p!(&["key", "key ring", "keyring", "keychain", "bunch of keys", "car key"], "brass or nickel silver", 8500.0, 0.13, 2.0),
    // A compact umbrella folded, 0.35 kg in 25 x 6 x 6 cm (0.9 L: 390 kg/m³); a long stick
    // umbrella, 0.5 kg in 85 x 8 x 8 cm (5.4 L: 90): 190, between them.
    p!(&["umbrella"], "fabric on a steel frame", 190.0, 1.0, 2.0),
    // A 50 g wristwatch, its strap closed, in 7 x 6 x 4.5 cm (0.19 L: 260 kg/m³); laid flat,
    // 24 x 4.5 x 1.2 cm (0.13 L: 385).
    p!(&["watch", "wristwatch", "smartwatch"], "steel case and strap", 320.0, 1.0, 1.6),
    // A 1 kg desk lamp, its arm up, in 40 x 15 x 40 cm (24 L).
    p!(&["lamp", "desk lamp", "table lamp"], "base, arm and shade", 42.0, 1.0, 2.0),
    // A lava lamp is a glass bottle of wax and water on a metal base: 1.4 kg in D 11 x 37 cm
    // (3.5 L).
    p!(&["lava lamp"], "glass bottle of wax and water on a base", 400.0, 1.0, 1.3),
    // A 150 g leather belt rolled up, 9 x 9 x 4 cm (0.32 L: 470 kg/m³); laid out,
    // 110 x 3.5 x 0.4 cm (0.15 L: 970).
    p!(&["belt"], "leather", 650.0, 1.0, 1.6),
    // A 50 mm paint brush, 40 g in 22 x 5 x 2 cm (0.22 L).
    p!(&["paint brush", "paintbrush"], "bristles in a wooden handle", 180.0, 1.0, 1.6),
    // A 20 x 25 cm picture frame with its glass, 0.4 kg in 20 x 25 x 2 cm (1 L).
    p!(&["picture frame", "photo frame"], "glass, board and a frame", 400.0, 1.0, 1.5),
    // 350 g shoe, ≈ 3 L: 120 kg/m³.
    p!(&["shoe", "sneaker"], "leather, rubber and foam", 120.0, 1.0, 1.6),
    // 400 g bowl, D 15 cm H 7 cm ≈ 1.2 L: 330 kg/m³.
    p!(&["bowl"], "ceramic", 2300.0, 0.14, 1.6),
    // 500 g dinner plate, D 26 cm H 2.5 cm ≈ 1.3 L: 380 kg/m³.
    p!(&["plate"], "ceramic", 2300.0, 0.165, 1.5),
    // 250 g empty jar, ≈ 0.6 L: 420 kg/m³.
    p!(&["jar", "glass jar"], "soda-lime glass", 2500.0, 0.17, 1.6),
    p!(&["vase"], "ceramic or glass", 2400.0, 0.17, 2.0),
    // 40 g spoon, bounding 18 x 4 x 2 cm (144 cm³): 280 kg/m³.
    p!(&["spoon", "fork", "knife", "cutlery", "butter knife", "table knife", "steak knife"], "stainless steel", 7900.0, 0.035, 2.0),

    // Tools. Hand tools are steel (7850) with plastic or wooden handles; the fill is the
    // typical tool's mass over its bounding envelope, from manufacturers' catalogue data.
    // 12 V drill-drivers: 0.9–1.3 kg with battery in about 20 x 6 x 20 cm (2.4 L), 18 V ones
    // 1.3–1.8 kg in 21 x 8 x 22 cm (3.7 L): 400–540 kg/m³ (a plastic shell around a motor,
    // a gearbox and battery cells).
    p!(&["drill", "power drill", "cordless drill", "drill driver", "impact driver", "electric drill"], "plastic shell around motor, gears and battery", 1500.0, 0.31, 1.5),
    // A 16 oz claw hammer: 0.45 kg head and a handle, 0.6 kg in 33 x 13 x 3 cm (1.3 L).
    p!(&["hammer", "claw hammer", "mallet"], "steel head on a handle", 7850.0, 0.06, 1.6),
    // 0.1 kg screwdriver in 20 x 3 x 3 cm (0.18 L).
    p!(&["screwdriver"], "steel shaft, plastic handle", 1200.0, 0.46, 1.5),
    // 0.2 kg combination wrench 20 x 4 x 1 cm (80 cm³); pliers 0.25 kg in 20 x 6 x 2 cm.
    p!(&["wrench", "spanner", "pliers"], "forged steel", 7850.0, 0.2, 1.6),
    // 0.3 kg 5 m tape measure in 8 x 8 x 4 cm (0.26 L).
    p!(&["tape measure", "measuring tape"], "steel tape in a plastic case", 1150.0, 1.0, 1.3),
    // Clamps: a 150 mm bar clamp 0.5 kg in 30 x 12 x 3 cm (1.1 L); C-clamps are solid iron.
    p!(&["clamp", "bar clamp", "c clamp", "spring clamp"], "steel and plastic", 7850.0, 0.06, 2.0),
    // 0.12 kg two-AA flashlight with batteries, D 3 cm x 16 cm (0.11 L).
    p!(&["flashlight", "torch"], "aluminium or plastic tube with batteries", 1100.0, 1.0, 1.5),
    // 23 g AA cell, D 14.5 mm x 50.5 mm (IEC 60086 size): 2760 kg/m³.
    p!(&["battery", "aa battery", "batteries"], "alkaline cell", 2760.0, 1.0, 1.2),
    // 0.3 kg glue gun in 20 x 4 x 17 cm (1.4 L): 220 kg/m³.
    p!(&["glue gun", "hot glue gun"], "plastic and heater", 1100.0, 0.2, 1.6),

    // Electronics and appliances: mass over the outer envelope from manufacturers'
    // specifications of typical products.
    // 1.4 kg 13" laptop, 30 x 21 x 1.6 cm (1.0 L).
    p!(&["laptop", "notebook computer"], "electronics in a shell", 1400.0, 1.0, 1.3),
    // 0.5 kg 11" tablet, 25 x 18 x 0.6 cm (0.27 L).
    p!(&["tablet", "ipad"], "electronics and glass", 1850.0, 1.0, 1.2),
    // 0.7 kg full-size keyboard, 44 x 13 x 3 cm (1.7 L).
    p!(&["keyboard"], "plastic keys on a plate", 410.0, 1.0, 1.5),
    // 0.25 kg over-ear headphones, 18 x 16 x 8 cm (2.3 L).
    p!(&["headphones", "headset"], "plastic, foam and drivers", 110.0, 1.0, 1.8),
    // 0.2 kg 10 Ah power bank, 10 x 6.5 x 2.3 cm (0.15 L).
    p!(&["power bank", "charger"], "lithium cells in a case", 1330.0, 1.0, 1.3),
    // 0.2 kg game controller, 16 x 10 x 6 cm (0.96 L).
    p!(&["controller", "game controller", "gamepad", "joystick"], "electronics and plastic", 210.0, 1.0, 1.5),
    // 1.0 kg empty 1.7 L electric kettle, 22 x 16 x 24 cm (8.4 L).
    p!(&["kettle", "electric kettle"], "steel or plastic shell", 120.0, 1.0, 1.7),
    // 1.5 kg two-slice toaster, 28 x 17 x 19 cm (9 L).
    p!(&["toaster"], "steel shell and heaters", 165.0, 1.0, 1.6),
    // 0.5 kg hair dryer, 25 x 9 x 22 cm (5 L).
    p!(&["hair dryer", "hairdryer", "blow dryer"], "plastic shell and motor", 100.0, 1.0, 1.8),
    // 0.55 kg portable speaker, 18 x 7 x 7 cm (0.9 L).
    p!(&["speaker", "bluetooth speaker"], "electronics, magnet and plastic", 610.0, 1.0, 1.5),
    // 0.5 kg camera body, 13 x 10 x 8 cm (1 L).
    p!(&["camera"], "electronics in a metal body", 480.0, 1.0, 1.5),
    // 30 g A60 bulb, D 6 cm x 11 cm (0.3 L).
    p!(&["light bulb", "bulb"], "glass and metal", 100.0, 1.0, 1.8),
    // Rice cookers: a 5.5-cup induction cooker about 4.5 kg in 26 x 36 x 22 cm (20 L), a
    // basic 6-cup one about 1.3 kg in 23 x 23 x 22 cm (12 L): 110–230 kg/m³.
    p!(&["rice cooker", "slow cooker", "pressure cooker", "instant pot"], "steel pot in a plastic shell", 160.0, 1.0, 1.5),
    // Vacuum cleaners are mostly air: a 1.2 kg handheld one in 43 x 13 x 16 cm (8.9 L),
    // a 6 kg canister one in 45 x 30 x 30 cm (40 L): 135–150 kg/m³. A robot vacuum is
    // packed denser: 3.4 kg in D 34 cm x 9.2 cm (8.4 L), 400 kg/m³.
    p!(&["vacuum", "vacuum cleaner", "handheld vacuum", "hand vacuum", "stick vacuum", "dustbuster"], "plastic shell, motor and dust bin", 145.0, 1.0, 1.6),
    p!(&["robot vacuum", "robotic vacuum", "roomba"], "plastic shell, motor, battery and brushes", 400.0, 1.0, 1.3),
    // Circuit boards with their parts: a Raspberry Pi 4, 46 g in 8.5 x 5.6 x 1.7 cm (81 cm³);
    // an Arduino Uno, 25 g in 6.9 x 5.3 x 1.5 cm (55 cm³): 450–570 kg/m³ (FR-4 laminate
    // itself is 1850).
    p!(&["circuit board", "printed circuit board", "pcb", "arduino", "raspberry pi", "motherboard", "development board", "dev board"], "FR-4 board and components", 1850.0, 0.27, 1.6),
    // 0.4 kg home router, 20 x 14 x 4 cm (1.1 L).
    p!(&["router", "modem"], "electronics in a plastic case", 360.0, 1.0, 1.6),

    // Toys.
    // 40 g 1:64 die-cast car, 7 x 3 x 2.5 cm (52 cm³).
    p!(&["toy car", "die cast car", "model car"], "zinc alloy and plastic", 770.0, 1.0, 1.6),
    // 0.1 kg 15 cm action figure in a 15 x 6 x 4 cm envelope (0.36 L).
    p!(&["action figure", "figurine", "doll"], "plastic", 280.0, 1.0, 1.8),
    // A toy of unknown kind: moulded plastic, mostly hollow or open (a 60 g vinyl animal of
    // 12 x 5 x 8 cm, 0.48 L: 125 kg/m³; a solid figure is denser, hence the spread).
    p!(&["toy", "toy animal", "animal toy", "toy figure"], "moulded plastic", 1040.0, 0.15, 2.2),
    // 0.1 kg mechanical kitchen timer, 7 x 7 x 5.5 cm (0.27 L); 0.25 kg alarm clock,
    // 12 x 6 x 11 cm (0.8 L).
    p!(&["timer", "kitchen timer", "clock", "alarm clock"], "plastic case and mechanism", 340.0, 1.0, 1.7),
    // 80 g 57 mm puzzle cube (185 cm³).
    p!(&["rubik", "rubiks cube", "puzzle cube"], "ABS", 430.0, 1.0, 1.3),

    // Sports things (regulation masses and sizes).
    // FIFA size 5: 410–450 g, 68–70 cm circumference (D 22 cm, 5.6 L): 77 kg/m³.
    p!(&["soccer ball", "football"], "inflated leather or PU", 77.0, 1.0, 1.15),
    // FIBA size 7: 567–650 g, 74.9–78 cm circumference (D 24.3 cm, 7.5 L): 81 kg/m³.
    p!(&["basketball"], "inflated rubber", 81.0, 1.0, 1.15),
    // FIVB: 260–280 g, 65–67 cm circumference (D 21 cm, 4.9 L): 55 kg/m³.
    p!(&["volleyball"], "inflated leather", 55.0, 1.0, 1.15),
    // MLB: 5–5.25 oz (142–149 g), 9–9.25 in circumference (D 7.4 cm, 212 cm³): 690 kg/m³.
    p!(&["baseball", "softball", "cricket ball"], "cork, yarn and leather", 690.0, 1.0, 1.2),
    // NHL: 6 oz (170 g), 3 in x 1 in (116 cm³): 1470 kg/m³.
    p!(&["hockey puck", "puck"], "vulcanised rubber", 1470.0, 1.0, 1.05),
    // WFDF ultimate disc: 175 g, D 27 cm x 3.2 cm (1.8 L): 96 kg/m³.
    p!(&["frisbee", "flying disc"], "polyethylene", 96.0, 1.0, 1.3),
    // A table tennis bat: 0.09 kg in 26 x 15 x 2.5 cm (0.98 L).
    p!(&["paddle", "bat", "racket", "racquet"], "wood or composite", 90.0, 1.0, 1.8),

    // Office things.
    // A ream of A4 at 80 g/m²: 500 x 0.0624 m² x 80 g = 2.5 kg in 29.7 x 21 x 5 cm (3.1 L).
    p!(&["ream", "ream of paper", "paper", "printer paper"], "paper", 800.0, 1.0, 1.15),
    // Rolls of tissue are loosely wound cellulose fibre (1500 kg/m³): a two-ply toilet roll
    // of 200 sheets of 11.4 x 10.2 cm at 2 x 17 g/m² is 79 g of tissue and a 6 g core in
    // D 11 cm H 11.4 cm (1.08 L): 79 kg/m³, 0.053 of fibre; a kitchen roll of 84 sheets of
    // 27.9 x 15.2 cm at 2 x 20 g/m² is 142 g and a 12 g core in D 12 cm H 27.9 cm (3.16 L):
    // 49 kg/m³, 0.033 of fibre.
    p!(&["toilet paper", "toilet roll", "toilet tissue", "roll of toilet paper"], "rolled tissue paper", 1500.0, 0.053, 1.4),
    p!(&["paper towel", "kitchen roll", "roll of paper towel"], "rolled tissue paper", 1500.0, 0.033, 1.5),
    // A hard spectacle case: about 60 g in 16 x 6.5 x 4 cm (0.42 L), a shell around air.
    p!(&["glasses case", "eyeglass case", "spectacle case", "sunglasses case"], "plastic or metal shell, lined", 145.0, 1.0, 1.6),
    // 0.1 kg pocket calculator, 15 x 8 x 1.5 cm (0.18 L).
    p!(&["calculator"], "electronics and plastic", 550.0, 1.0, 1.4),
    // Vinyl erasers: PVC about 1400 kg/m³.
    p!(&["eraser", "rubber eraser"], "vinyl", 1400.0, 1.0, 1.2),
    // 0.45 kg 2-ring binder, 32 x 29 x 4 cm (3.7 L) empty.
    p!(&["binder", "folder", "file folder"], "board and steel rings", 120.0, 1.0, 1.8),
    // Pads of paper: paper at about 750 kg/m³ (a 76 mm pad of 100 sheets, 45 g, 7.6 x 7.6 x 1 cm).
    p!(&["sticky notes", "notepad", "post it"], "paper", 750.0, 1.0, 1.2),

    // Craft things. A chenille stem (a pipe cleaner) is two twisted steel wires holding a
    // polyester pile: a 100-stem pack of 30 cm x 6 mm stems weighs about 100 g, 1 g a stem
    // in its own 8.5 cm³ cylinder (118 kg/m³); bundled in their bag, the pile's loose ends
    // and the bag's slack leave about a fifth air: 95 kg/m³, with a wide spread (the pile
    // compresses, and packs are sold at 25 to 300 stems).
    p!(&["pipe cleaner", "chenille stem", "fuzzy stick"], "steel wire in polyester pile", 118.0, 0.8, 1.8),

    // Personal things: mass over the outer envelope of typical products.
    // A deodorant stick, 85 g of product in a 20 g case of 7 x 3.5 x 13 cm (0.32 L).
    p!(&["deodorant", "antiperspirant", "deodorant stick"], "wax stick in a plastic case", 330.0, 1.0, 1.5),
    // A manual toothbrush, 18 g in 19 x 1.5 x 2.5 cm (71 cm³); an electric one, 120 g with
    // its battery in 25 x 3 x 3 cm (0.23 L).
    p!(&["toothbrush"], "polypropylene handle and nylon bristles", 250.0, 1.0, 1.6),
    p!(&["electric toothbrush"], "plastic handle around a motor and battery", 530.0, 1.0, 1.3),
    // A 15 g comb in 18 x 4.5 x 0.5 cm (40 cm³): its teeth leave the rest air. A paddle
    // hairbrush, 80 g in 24 x 7 x 4.5 cm (0.76 L), is mostly the air among its bristles.
    p!(&["comb"], "plastic", 375.0, 1.0, 1.7),
    p!(&["hairbrush", "hair brush", "paddle brush"], "plastic handle and bristles", 105.0, 1.0, 1.8),
    // A leather bifold wallet with cards, about 150 g in 11.5 x 9 x 2 cm (0.21 L).
    p!(&["wallet", "card holder"], "leather and cards", 700.0, 1.0, 1.5),
    // A 40 g glue stick: the stick and its tube, 50 g in D 3.2 x 11.5 cm (92 cm³).
    p!(&["glue stick"], "soap-gel stick in a plastic tube", 540.0, 1.0, 1.2),
    // A 60 cm aluminium spirit level, 0.4 kg in 60 x 5.5 x 2.5 cm (0.83 L).
    p!(&["spirit level", "bubble level", "torpedo level"], "aluminium profile and vials", 480.0, 1.0, 1.5),
    // A 60 W pen soldering iron, 50 g without its cord in 20 x 2.5 x 2.5 cm (125 cm³).
    p!(&["soldering iron"], "steel tip, heater and plastic grip", 400.0, 1.0, 1.6),
    // A 30 cm desk globe: a hollow plastic sphere on a stand, about 1 kg in 30 x 30 x 40 cm
    // (36 L).
    p!(&["globe", "desk globe"], "hollow plastic sphere on a stand", 28.0, 1.0, 2.0),
    // A snow globe is a glass dome full of water on a resin base: a 10 cm one, about 0.9 kg
    // in 10 x 10 x 12 cm (1.2 L).
    p!(&["snow globe"], "water in a glass dome on a resin base", 750.0, 1.0, 1.3),

    // Kitchen things that are not vessels.
    // 2.5 kg 26 cm cast-iron skillet in 26 x 44 x 5 cm (5.7 L); a 1 kg aluminium pan 200.
    p!(&["skillet", "frying pan", "pan"], "cast iron or aluminium", 7200.0, 0.045, 2.0),
    // 60 g spatula, 30 x 7 x 2 cm (0.42 L).
    p!(&["spatula", "ladle", "whisk"], "nylon or steel", 140.0, 1.0, 1.8),
    // 1.5 kg 30 x 20 x 2 cm wooden chopping board: wood at full fill.
    p!(&["cutting board", "chopping board"], "wood or plastic", 700.0, 1.0, 1.4),
    // 0.3 kg empty 2 L plastic pitcher, bounding 2.6 L.
    p!(&["pitcher"], "plastic", 950.0, 0.12, 1.6),
];

/// The prior for labels no entry matches: the median effective density of the table, with a
/// wide interval.
pub const GENERIC: Prior = Prior {
    keys: &[],
    material: "unknown (generic household prior)",
    density_kg_m3: 450.0,
    fill: 1.0,
    spread: 3.0,
};

/// Relative uncertainty of the measured volume (combined with the prior's spread).
pub const VOLUME_SPREAD: f64 = 1.12;

/// A wall material: density and the usual wall thickness of containers and vessels made of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    pub words: &'static [&'static str],
    pub name: &'static str,
    pub density_kg_m3: f64,
    /// Wall of a container (box, bottle, can) of this material, metres.
    pub container_m: f64,
    /// Wall of a vessel (bowl, cup, plate) of this material, metres.
    pub vessel_m: f64,
}

/// Wall materials. Densities: Engineering ToolBox (paperboard 700, PE/PET 950–1380, glass
/// 2500, steel 7850, aluminium 2700, stoneware 2300, PP 905, wood 600 per the USDA Wood
/// Handbook). Thicknesses: folding cartons are 0.35–0.6 mm board (ECMA/Pro Carton
/// guidance); blow-moulded PE/PET bottles 0.3–1 mm; glass bottles and jars 2–4 mm;
/// tinplate food cans 0.15–0.3 mm; aluminium drink cans ~0.1 mm; ceramic tableware 4–6 mm;
/// plastic tableware 1.5–2.5 mm; paper cups ~0.4 mm; stainless bowls ~0.8 mm.
#[rustfmt::skip]
pub const WALLS: &[Wall] = &[
    Wall { words: &["cardboard", "paperboard", "paper", "carton"], name: "paperboard", density_kg_m3: 700.0, container_m: 0.0005, vessel_m: 0.0004 },
    Wall { words: &["plastic", "pet", "hdpe", "polyethylene", "polypropylene", "acrylic"], name: "plastic", density_kg_m3: 1000.0, container_m: 0.0006, vessel_m: 0.002 },
    Wall { words: &["glass"], name: "glass", density_kg_m3: 2500.0, container_m: 0.003, vessel_m: 0.003 },
    Wall { words: &["steel", "metal", "tin", "iron", "stainless"], name: "steel", density_kg_m3: 7850.0, container_m: 0.00025, vessel_m: 0.0008 },
    Wall { words: &["aluminium", "aluminum"], name: "aluminium", density_kg_m3: 2700.0, container_m: 0.0001, vessel_m: 0.001 },
    Wall { words: &["ceramic", "porcelain", "stoneware", "earthenware", "china"], name: "ceramic", density_kg_m3: 2300.0, container_m: 0.005, vessel_m: 0.005 },
    Wall { words: &["wooden", "wood", "bamboo"], name: "wood", density_kg_m3: 600.0, container_m: 0.005, vessel_m: 0.006 },
];

pub(super) fn wall(name: &str) -> Wall {
    *WALLS
        .iter()
        .find(|w| w.name == name)
        .expect("a listed wall")
}

/// A container: what it is made of by default, and the share of its inner volume its
/// contents usually take (the headspace left by filling; powders settle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Container {
    pub words: &'static [&'static str],
    pub name: &'static str,
    pub wall: &'static str,
    pub fill: f64,
}

/// Containers. Fill: liquids are filled to leave 5–10% headspace; dry goods settle in
/// their boxes and bags to about 85–90% (packaging slack-fill guidance, 21 CFR 100.100);
/// cans are filled to within a few millimetres of the lid.
#[rustfmt::skip]
pub const CONTAINERS: &[Container] = &[
    Container { words: &["box", "carton", "package", "pack"], name: "box", wall: "paperboard", fill: 0.88 },
    Container { words: &["bottle", "jug", "flask"], name: "bottle", wall: "plastic", fill: 0.92 },
    Container { words: &["can", "tin"], name: "can", wall: "steel", fill: 0.95 },
    Container { words: &["jar"], name: "jar", wall: "glass", fill: 0.92 },
    Container { words: &["bag", "pouch", "sachet"], name: "bag", wall: "plastic", fill: 0.85 },
    Container { words: &["tub", "canister", "container", "shaker", "tube"], name: "tub", wall: "plastic", fill: 0.88 },
];

/// Contents, by their bulk density (the mass of a filled volume, voids between pieces
/// included).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contents {
    pub words: &'static [&'static str],
    pub name: &'static str,
    pub density_kg_m3: f64,
    /// The container that holds it when the label names none ("mustard" → a bottle).
    pub usual: &'static str,
    /// Multiplicative uncertainty of the bulk density.
    pub spread: f64,
}

/// Bulk densities: granulated sugar 800–880, table salt 1150–1250, wheat flour ~590, raw
/// rice 750–850, ground coffee 330–450, breakfast cereal flakes 100–200, dry pasta 400–500,
/// nuts 500–600, potato chips 60–100 (Engineering ToolBox, "Bulk Density – Food
/// Products"; FAO/INFOODS Density Database v2). Liquids: water 1000; juice and soft drinks
/// 1030–1050; milk 1030; vegetable oil 920; vinegar 1010; liquid soap, shampoo and dish
/// detergent 1010–1050; household bleach (5–8% hypochlorite) 1080–1110; prepared mustard
/// 1050–1100; ketchup 1100–1150; mayonnaise ~910; honey ~1420; syrup ~1330; soups and
/// canned vegetables in brine 1020–1060 (FAO/INFOODS; manufacturers' safety data sheets);
/// body wash, hand cream, sunscreen and mouthwash 1000–1060, toothpaste (specific gravity) 1.3–1.6
/// (manufacturers' safety data sheets).
/// An aerosol can's liquid phase, product and liquefied propellant (LPG 510–580 kg/m³ at
/// 20 °C, water- or solvent-based products 800–1000), about 800 kg/m³, fills no more than
/// 90% of the can's capacity (EU Aerosol Dispensers Directive 75/324/EEC); a 400 mL fill in
/// a 65 x 195 mm can of 0.6 L fills two thirds: 0.67 x 800 over the cans' fill of 0.95 is
/// 560 kg/m³ of contents, with a spread for part-used cans and propellant-rich products.
/// Dessert mixes (a box of gelatin or pudding) are a dry powder, mostly sugar, the first
/// ingredient on their labels; instant pudding adds starch, a finer powder that pours lighter
/// than granulated sugar (800–880): about 730 kg/m³, with a spread from 580 to 910. Made up,
/// they are a sugar solution of about 15% (1.06 g/cm³, the sucrose solution tables of the
/// CRC Handbook of Chemistry and Physics): [`PREPARED_DESSERT`].
/// Crackers and biscuits have no handbook value: a typical 250 g box of crackers
/// (16 x 6 x 21 cm, 2 L; the table's prior below) holds them at 125 kg/m³ of the box, so at
/// the boxes' 88% fill about 145 kg/m³, with a wide spread (wafers and cookies pack denser).
/// Facial tissues have no handbook value either: a flat box of 160 two-ply sheets (20.8 x
/// 21.3 cm at 2 x 15 g/m², the usual basis weight of a facial tissue ply) holds 210 g in
/// 24 x 12 x 8.6 cm (2.5 L), 85 kg/m³ of the box, so at the boxes' fill about 100 kg/m³,
/// with a wide spread (boxes are sold at 50 to 250 sheets).
/// Yogurt by its composition (see the foods of [`PRIORS`]): plain whole-milk yogurt, 88%
/// water, 3.5 protein, 3.3 fat, 4.7 carbohydrate and 0.7 ash, is 1025 kg/m³.
#[rustfmt::skip]
pub const CONTENTS: &[Contents] = &[
    Contents { words: &["sugar"], name: "granulated sugar", density_kg_m3: 850.0, usual: "box", spread: 1.1 },
    Contents { words: &["salt"], name: "salt", density_kg_m3: 1200.0, usual: "tub", spread: 1.1 },
    Contents { words: &["flour"], name: "flour", density_kg_m3: 590.0, usual: "bag", spread: 1.15 },
    Contents { words: &["rice"], name: "rice", density_kg_m3: 800.0, usual: "bag", spread: 1.1 },
    Contents { words: &["coffee"], name: "ground coffee", density_kg_m3: 400.0, usual: "can", spread: 1.2 },
    Contents { words: &["cereal", "cornflakes", "flakes", "oats", "oatmeal"], name: "cereal", density_kg_m3: 150.0, usual: "box", spread: 1.4 },
    Contents { words: &["pasta", "spaghetti", "macaroni"], name: "dry pasta", density_kg_m3: 450.0, usual: "box", spread: 1.25 },
    Contents { words: &["nut", "nuts", "cashews", "peanuts", "almonds"], name: "nuts", density_kg_m3: 550.0, usual: "can", spread: 1.2 },
    Contents { words: &["cracker", "crackers", "cookie", "cookies", "biscuit", "biscuits", "wafer", "wafers"], name: "crackers", density_kg_m3: 145.0, usual: "box", spread: 1.5 },
    Contents { words: &["tissues", "tissue"], name: "facial tissues", density_kg_m3: 100.0, usual: "box", spread: 1.5 },
    Contents { words: &["chips", "crisps"], name: "potato chips", density_kg_m3: 80.0, usual: "bag", spread: 1.4 },
    Contents { words: &["water"], name: "water", density_kg_m3: 1000.0, usual: "bottle", spread: 1.05 },
    Contents { words: &["juice", "soda", "cola", "lemonade", "beer", "drink", "beverage"], name: "beverage", density_kg_m3: 1040.0, usual: "bottle", spread: 1.05 },
    Contents { words: &["milk"], name: "milk", density_kg_m3: 1030.0, usual: "carton", spread: 1.05 },
    Contents { words: &["yogurt", "yoghurt"], name: "yogurt", density_kg_m3: 1025.0, usual: "tub", spread: 1.05 },
    Contents { words: &["oil"], name: "vegetable oil", density_kg_m3: 920.0, usual: "bottle", spread: 1.05 },
    Contents { words: &["vinegar"], name: "vinegar", density_kg_m3: 1010.0, usual: "bottle", spread: 1.05 },
    Contents { words: &["bleach", "liquid", "cleanser", "cleaner", "detergent", "soap", "shampoo", "conditioner", "lotion", "sunscreen", "sunblock", "wash", "mouthwash", "cream", "gel", "spray"], name: "household liquid", density_kg_m3: 1060.0, usual: "bottle", spread: 1.1 },
    Contents { words: &["aerosol", "hairspray"], name: AEROSOL, density_kg_m3: 560.0, usual: "can", spread: 1.3 },
    Contents { words: &["toothpaste"], name: "toothpaste", density_kg_m3: 1400.0, usual: "tube", spread: 1.15 },
    Contents { words: &["mustard"], name: "prepared mustard", density_kg_m3: 1075.0, usual: "bottle", spread: 1.08 },
    Contents { words: &["ketchup", "sauce", "dressing"], name: "sauce", density_kg_m3: 1100.0, usual: "bottle", spread: 1.08 },
    Contents { words: &["mayonnaise", "mayo"], name: "mayonnaise", density_kg_m3: 910.0, usual: "jar", spread: 1.05 },
    Contents { words: &["honey"], name: "honey", density_kg_m3: 1420.0, usual: "jar", spread: 1.05 },
    Contents { words: &["syrup"], name: "syrup", density_kg_m3: 1330.0, usual: "bottle", spread: 1.08 },
    Contents { words: &["soup", "beans", "tomatoes", "corn", "peas", "tuna", "meat", "spam"], name: "canned food", density_kg_m3: 1040.0, usual: "can", spread: 1.1 },
    Contents { words: &["jelly", "jam"], name: "jam or jelly", density_kg_m3: 1300.0, usual: "jar", spread: 1.15 },
    Contents { words: &["gelatin", "pudding", "jello"], name: "dessert mix", density_kg_m3: 730.0, usual: "box", spread: 1.25 },
    Contents { words: &["pepper", "spice", "cinnamon", "paprika"], name: "ground spice", density_kg_m3: 500.0, usual: "tub", spread: 1.3 },
];

/// The name of [`CONTENTS`]' aerosol entry, which a spray in a can reads as.
pub const AEROSOL: &str = "aerosol product and propellant";

/// A gelatin or pudding dessert made up, in a cup, tub or jar (see [`CONTENTS`]).
pub const PREPARED_DESSERT: Contents = Contents {
    words: &["pudding"],
    name: "prepared dessert",
    density_kg_m3: 1060.0,
    usual: "tub",
    spread: 1.1,
};

/// Coffee served in a cup or a mug is the drink, about as dense as water (brewed coffee is
/// 1–1.5% dissolved solids), not the ground coffee of a can.
pub const BREWED: Contents = Contents {
    words: &["coffee"],
    name: "brewed coffee",
    density_kg_m3: 1000.0,
    usual: "bottle",
    spread: 1.05,
};

/// The share of a vessel's inside that what is served in it fills: a drink is poured to
/// about a centimetre below the rim, 0.89 of a 9.5 cm mug; soup and cereal are served a
/// little lower, hence the spread of what is served.
pub const SERVED_FILL: f64 = 0.85;

/// Vessels: open shells whose mass is their walls (the envelope's cavity counts in the
/// envelope, not in the mass). Material: ceramic unless the label says otherwise.
pub(super) const VESSELS: &[&str] = &[
    "bowl", "mug", "cup", "plate", "vase", "pot", "dish", "teacup", "pitcher", "bucket",
];
